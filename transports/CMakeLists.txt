find_package(cppzmq REQUIRED)
find_package(msgpack REQUIRED)

toch_add_library(transports
  SOURCES
    src/codec.cc
    src/curve.cc
    src/endpoint_exposure.cc
    src/link_monitor.cc
    src/log_safe.cc
    src/messages.cc
    src/zap_handler.cc
    src/zmq_endpoints.cc
  PUBLIC_DEPS
    toch::core
    cppzmq
  PRIVATE_DEPS
    msgpackc-cxx
    spdlog::spdlog
    Threads::Threads
)
# msgpack-c's C++ API is used header-only, without its Boost adaptors.
target_compile_definitions(toch_transports PRIVATE MSGPACK_NO_BOOST)
