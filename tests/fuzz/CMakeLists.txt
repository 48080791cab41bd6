# libFuzzer targets (clang only). The codec's sources are compiled into the fuzzer itself, so that
# they carry the coverage instrumentation without changing how `toch::transports` is built.
find_package(msgpack REQUIRED)

set(TOCH_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined)
add_executable(codec_fuzz
  codec_fuzz.cc
  ${PROJECT_SOURCE_DIR}/transports/src/codec.cc
  ${PROJECT_SOURCE_DIR}/transports/src/messages.cc)
target_include_directories(codec_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/transports/include)
target_link_libraries(codec_fuzz PRIVATE toch::core msgpackc-cxx)
target_compile_definitions(codec_fuzz PRIVATE MSGPACK_NO_BOOST)
target_compile_options(codec_fuzz PRIVATE ${TOCH_FUZZ_FLAGS})
target_link_options(codec_fuzz PRIVATE ${TOCH_FUZZ_FLAGS})
toch_set_warnings(codec_fuzz)
