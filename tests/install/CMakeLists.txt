# A project outside the tree that finds the installed toch-stream and links its libraries.
cmake_minimum_required(VERSION 3.22)
project(toch_install_consumer CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(toch REQUIRED)
add_executable(consumer consumer.cc)
target_link_libraries(consumer PRIVATE toch::core toch::filter)
