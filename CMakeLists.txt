cmake_minimum_required(VERSION 3.22)
project(toch-stream VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TOCH_BUILD_TESTS "Build the GoogleTest suites" ON)
option(TOCH_BUILD_BENCH "Build the Google Benchmark micro-benchmarks" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(TochTarget)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(embree 3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)

# Where the shipped assets (the default hand, configs) live in the source tree.
set(TOCH_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)

add_subdirectory(core)
add_subdirectory(filter)
add_subdirectory(transports)
add_subdirectory(service)
add_subdirectory(replay)
add_subdirectory(viz)
add_subdirectory(eval)
add_subdirectory(training)
add_subdirectory(apps)

if(TOCH_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(TOCH_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

include(CMakePackageConfigHelpers)
install(EXPORT tochTargets NAMESPACE toch:: DESTINATION lib/cmake/toch)
configure_package_config_file(cmake/tochConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/tochConfig.cmake
                              INSTALL_DESTINATION lib/cmake/toch)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/tochConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/tochConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/tochConfigVersion.cmake
        DESTINATION lib/cmake/toch)
