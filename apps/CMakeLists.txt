# OpenCV draws the PNG figures of `toch eval` and `toch demo` (with toch::viz).
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

add_executable(toch
  main.cc
  progress.cc
  bench_command.cc
  bench_e2e.cc
  cli_util.cc
  child_process.cc
  config.cc
  demo_command.cc
  demo_figures.cc
  eval_command.cc
  field_command.cc
  hand_command.cc
  hand_options.cc
  keygen_command.cc
  metrics_command.cc
  offline_cli.cc
  offline_config.cc
  record_command.cc
  refine_command.cc
  refine_offline_command.cc
  refiner_config.cc
  replay_command.cc
  service_config.cc
  synth_command.cc
  train_command.cc
  transfer_command.cc
)
target_link_libraries(toch PRIVATE toch::core toch::filter toch::replay toch::service toch::transports toch::viz toch::eval toch::training CLI11::CLI11 nlohmann_json::nlohmann_json yaml-cpp
  opencv_core opencv_imgproc opencv_imgcodecs)
target_compile_definitions(toch PRIVATE
  TOCH_VERSION="${PROJECT_VERSION}"
  TOCH_SOURCE_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
toch_set_warnings(toch)
install(TARGETS toch RUNTIME DESTINATION bin)
install(PROGRAMS ${PROJECT_SOURCE_DIR}/scripts/import_mano.py ${PROJECT_SOURCE_DIR}/scripts/tochhand.py
        DESTINATION share/toch/scripts)
