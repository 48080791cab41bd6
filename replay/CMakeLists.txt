find_package(msgpack REQUIRED)

toch_add_library(replay
  SOURCES
    src/dataset.cc
    src/evaluation.cc
    src/noise.cc
    src/objects.cc
    src/capture.cc
    src/player.cc
    src/recorder.cc
    src/recording.cc
    src/synth.cc
  PUBLIC_DEPS
    toch::core
    toch::transports
  PRIVATE_DEPS
    msgpackc-cxx
    nlohmann_json::nlohmann_json
    Threads::Threads
)
target_include_directories(toch_replay PRIVATE src)
# msgpack-c's C++ API is used header-only, without its Boost adaptors.
target_compile_definitions(toch_replay PRIVATE MSGPACK_NO_BOOST)
