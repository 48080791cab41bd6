include(GoogleTest)

# One GoogleTest executable per module. Tests find the source tree's assets (the embedded hand, the
# YCB scans under data/ycb, the shipped models) through TOCH_SOURCE_DIR.
function(toch_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE TOCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  toch_set_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 300)
endfunction()

toch_add_test(mesh_io_test SOURCES mesh_io_test.cc DEPS toch::core)
toch_add_test(mesh_repair_test SOURCES mesh_repair_test.cc DEPS toch::core spdlog::spdlog)
toch_add_test(metrics_test SOURCES metrics_test.cc DEPS toch::core)
toch_add_test(geometry_test SOURCES geometry_test.cc DEPS toch::core)
toch_add_test(hand_model_test SOURCES hand_model_test.cc DEPS toch::core)
toch_add_test(field_test SOURCES field_test.cc DEPS toch::core)
toch_add_test(template_map_test SOURCES template_map_test.cc DEPS toch::core)
toch_add_test(transports_test SOURCES transports_test.cc DEPS toch::transports)
toch_add_test(transports_security_test SOURCES transports_security_test.cc DEPS toch::transports)
toch_add_test(fitter_test SOURCES fitter_test.cc DEPS toch::filter)
toch_add_test(keypoint_fitter_test SOURCES keypoint_fitter_test.cc DEPS toch::filter)

# Python tests of the hand model scripts (Debian's Python with numpy and scipy).
add_test(NAME python_tochhand COMMAND /usr/bin/python3 -m unittest discover -s tests/python -p test_tochhand.py WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME python_import_mano COMMAND /usr/bin/python3 -m unittest discover -s tests/python -p test_import_mano.py WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME python_webxr_hand COMMAND /usr/bin/python3 tests/python/run_tests.py test_webxr_hand.CommittedFileTest WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME python_webxr_hand_rederive COMMAND /usr/bin/python3 tests/python/run_tests.py test_webxr_hand.RederiveTest WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(python_webxr_hand_rederive PROPERTIES SKIP_RETURN_CODE 77)

option(TOCH_BUILD_FUZZERS "Build the libFuzzer targets (needs clang)" OFF)
if(TOCH_BUILD_FUZZERS)
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    add_subdirectory(fuzz)
  else()
    message(WARNING "TOCH_BUILD_FUZZERS needs clang; the fuzzers are not built")
  endif()
endif()

add_test(NAME python_cli COMMAND /usr/bin/python3 -m unittest test_cli
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_cli PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# Imported MANO files, right and left, posed by `toch hand export` against MANO's equations.
add_test(NAME python_mano_posing COMMAND /usr/bin/python3 -m unittest test_mano_posing
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_mano_posing PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
toch_add_test(one_euro_test SOURCES one_euro_test.cc DEPS toch::filter)
toch_add_test(jitter_estimator_test SOURCES jitter_estimator_test.cc DEPS toch::filter)
toch_add_test(field_fusion_test SOURCES field_fusion_test.cc DEPS toch::filter)
toch_add_test(correction_bound_test SOURCES correction_bound_test.cc DEPS toch::filter)
toch_add_test(filter_network_test SOURCES filter_network_test.cc DEPS toch::filter)
target_include_directories(filter_network_test PRIVATE ${PROJECT_SOURCE_DIR}/filter/src)
# The loss is internal to the filter: its test reads the private header and LibTorch.
find_package(Torch REQUIRED)
toch_add_test(loss_test SOURCES loss_test.cc DEPS toch::filter)
target_include_directories(loss_test PRIVATE ${PROJECT_SOURCE_DIR}/filter/src)
target_link_libraries(loss_test PRIVATE ${TORCH_LIBRARIES})
# The trace is internal to the filter: its test reads the private header.
toch_add_test(field_trace_test SOURCES field_trace_test.cc DEPS toch::filter)
target_include_directories(field_trace_test PRIVATE ${PROJECT_SOURCE_DIR}/filter/src)
toch_add_test(replay_test SOURCES replay_test.cc DEPS toch::replay)
toch_add_test(grasp_test SOURCES grasp_test.cc DEPS toch::replay)
toch_add_test(capture_test SOURCES capture_test.cc DEPS toch::replay)
toch_add_test(refiner_test SOURCES refiner_test.cc DEPS toch::filter)
toch_add_test(service_test SOURCES service_test.cc DEPS toch::service)
add_test(NAME python_refine_service COMMAND /usr/bin/python3 -m unittest test_refine_service
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_refine_service PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# Hostile and odd input mixed 1:1 with valid frames, restarts, bursts, many stream ids.
add_test(NAME python_service_robustness COMMAND /usr/bin/python3 -m unittest test_service_robustness
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_service_robustness PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# CURVE on both of the service's sockets: only an authorised client is served.
add_test(NAME python_service_security COMMAND /usr/bin/python3 -m unittest test_service_security
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_service_security PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# toch bench --mode e2e, quick: the report's shape, its table and its picture.
add_test(NAME python_bench_e2e COMMAND /usr/bin/python3 -m unittest test_bench_e2e
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_bench_e2e PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# Two toch refine processes sharing four streams by stream id (docs/DEPLOY.md).
add_test(NAME python_scale_out COMMAND /usr/bin/python3 -m unittest test_scale_out
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_scale_out PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# A keypoint tracker's stream (protocol 1.2) through `toch refine`, answered with keypoints.
add_test(NAME python_keypoint_stream COMMAND /usr/bin/python3 -m unittest test_keypoint_stream
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_keypoint_stream PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# `toch record` and `toch replay` around `toch refine`, as separate processes on loopback.
add_test(NAME python_noise_sets COMMAND /usr/bin/python3 -m unittest test_noise_sets
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_noise_sets PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")

add_test(NAME python_record_replay COMMAND /usr/bin/python3 -m unittest test_record_replay
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_record_replay PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# A user's own (MANO-like, test-built) hand model through synth, refine, refine-offline, eval and
# train with --hand.
add_test(NAME python_hand_models COMMAND /usr/bin/python3 -m unittest test_hand_models
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_hand_models PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# The errors a user can cause: each names its cause and its fix.
add_test(NAME python_user_errors COMMAND /usr/bin/python3 -m unittest test_user_errors
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_user_errors PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# clients/ installed as a package into a venv that sees Debian's python3-zmq and python3-msgpack.
add_test(NAME python_client_package COMMAND /usr/bin/python3 -m unittest test_client_package
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
# The tracker adapters of clients/adapters: their conversions and input checks, what they put on
# the wire, and the real `toch refine`, `toch eval` and `toch replay` on their output.
add_test(NAME python_adapters COMMAND /usr/bin/python3 -m unittest test_adapters
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
add_test(NAME python_adapters_refine COMMAND /usr/bin/python3 -m unittest test_adapters_refine
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_adapters_refine PROPERTIES ENVIRONMENT "TOCH_BIN=$<TARGET_FILE:toch>")
# `toch eval` end to end: runs the `toch` binary, reads its PNGs back with OpenCV.
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
toch_add_test(eval_test SOURCES eval_test.cc DEPS toch::replay toch::filter nlohmann_json::nlohmann_json opencv_imgcodecs)
target_compile_definitions(eval_test PRIVATE TOCH_BIN="$<TARGET_FILE:toch>")
add_dependencies(eval_test toch)
# `toch demo` end to end: runs the `toch` binary with the shipped model, reads its PNGs back.
toch_add_test(demo_test SOURCES demo_test.cc DEPS nlohmann_json::nlohmann_json opencv_core opencv_imgcodecs)
target_compile_definitions(demo_test PRIVATE TOCH_BIN="$<TARGET_FILE:toch>")
add_dependencies(demo_test toch)
toch_add_test(eval_library_test SOURCES eval_library_test.cc DEPS toch::eval)
toch_add_test(training_test SOURCES training_test.cc DEPS toch::training toch::replay)
toch_add_test(wire_load_test SOURCES wire_load_test.cc DEPS toch::eval)
toch_add_test(stage_bench_test SOURCES stage_bench_test.cc DEPS toch::eval)
toch_add_test(offline_test SOURCES offline_test.cc DEPS toch::filter toch::replay)
toch_add_test(viz_test SOURCES viz_test.cc DEPS toch::viz)

# `cmake --install` gives another project a working find_package(toch).
add_test(NAME install_consumer COMMAND bash ${PROJECT_SOURCE_DIR}/tests/install/run.sh ${PROJECT_BINARY_DIR})
set_tests_properties(install_consumer PROPERTIES PASS_REGULAR_EXPRESSION "default hand: [0-9]+ vertices")
