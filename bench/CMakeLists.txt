# Google Benchmark micro-benchmarks. The speed targets of the project are checked here, never by
# timed unit tests. Run one with `build/bench/<name>`; `toch bench` wraps the latency benchmarks.
function(toch_add_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE TOCH_YCB_DIR="${PROJECT_SOURCE_DIR}/data/ycb")
  toch_set_warnings(${name})
endfunction()

toch_add_benchmark(field_benchmark SOURCES field_benchmark.cc DEPS toch::core)
toch_add_benchmark(network_benchmark SOURCES network_benchmark.cc DEPS toch::filter)
toch_add_benchmark(fitter_benchmark SOURCES fitter_benchmark.cc DEPS toch::filter)
