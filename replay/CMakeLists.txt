find_package(msgpack REQUIRED)
find_package(Ceres REQUIRED)

toch_add_library(replay
  SOURCES
    src/dataset.cc
    src/evaluation.cc
    src/force_closure.cc
    src/grasp_planner.cc
    src/grasp_quality.cc
    src/grasp_taxonomy.cc
    src/hand_anatomy.cc
    src/noise.cc
    src/objects.cc
    src/capture.cc
    src/player.cc
    src/recorder.cc
    src/recording.cc
    src/synth.cc
    src/synth_report.cc
    src/grasp_pictures.cc
  PUBLIC_DEPS
    toch::core
    toch::transports
  PRIVATE_DEPS
    Ceres::ceres
    msgpackc-cxx
    nlohmann_json::nlohmann_json
    Threads::Threads
)
target_include_directories(toch_replay PRIVATE src)
# msgpack-c's C++ API is used header-only, without its Boost adaptors.
target_compile_definitions(toch_replay PRIVATE MSGPACK_NO_BOOST)
