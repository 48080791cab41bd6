# The live service: the receive path, the per-stream workers and the publication of `toch refine`,
# and the one conversion between the wire's messages and the refiner's types.
toch_add_library(service
  SOURCES
    src/frame_order.cc
    src/latency_window.cc
    src/refine_service.cc
    src/stream_queue.cc
    src/stream_shard.cc
    src/wire.cc
  PUBLIC_DEPS
    toch::core
    toch::filter
    toch::transports
  PRIVATE_DEPS
    spdlog::spdlog
)
