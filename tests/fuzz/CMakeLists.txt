# libFuzzer targets (clang only). The codec's sources are compiled into the fuzzer itself, so that
# they carry the coverage instrumentation without changing how `toch::transports` is built.
find_package(msgpack REQUIRED)

# A sanitizer report of undefined behaviour is fatal, as a crash is, so that the run fails on it.
set(TOCH_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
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

# Writes the seed corpus tests/fuzz/corpus (README.md beside this file).
add_executable(codec_fuzz_corpus codec_corpus.cc)
target_link_libraries(codec_fuzz_corpus PRIVATE toch::transports msgpackc-cxx)
target_compile_definitions(codec_fuzz_corpus PRIVATE MSGPACK_NO_BOOST)
toch_set_warnings(codec_fuzz_corpus)
