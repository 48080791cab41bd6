# The quality benchmark behind `toch eval` (docs/EVAL.md): the method runner, the One Euro
# tuning, the targets, the report and its figures (drawn with OpenCV through toch::viz); and the
# per-stage scaling benchmark behind `toch bench --mode stages`.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

toch_add_library(eval
  SOURCES
    src/evaluator.cc
    src/one_euro_tuning.cc
    src/plots.cc
    src/report.cc
    src/results.cc
    src/sequences.cc
    src/stage_bench.cc
    src/targets.cc
    src/e2e_report.cc
    src/wire_load.cc
  PUBLIC_DEPS
    toch::core
    toch::filter
    toch::replay
    toch::service
    toch::transports
    nlohmann_json::nlohmann_json
  PRIVATE_DEPS
    toch::viz
    spdlog::spdlog
    opencv_core
    opencv_imgproc
    opencv_imgcodecs
)
