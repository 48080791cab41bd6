find_package(Ceres REQUIRED)
find_package(Torch REQUIRED)

# Ceres is public: hand_cost.h exposes the fitter's cost functions as Ceres types.
toch_add_library(filter
  SOURCES src/fitter.cc src/hand_cost.cc src/keypoint_fitter.cc src/hand_observation_fitter.cc
    src/network.cc src/network_eigen.cc src/network_query.cc src/field_trace.cc src/network_module.cc src/denoiser.cc
    src/field_dataset.cc src/training.cc src/training_report.cc
    src/jitter_estimator.cc src/field_fusion.cc src/correction_bound.cc src/correspondence_gate.cc src/one_euro.cc src/refiner.cc src/offline.cc src/latency.cc src/network_hand.cc
  PUBLIC_DEPS toch::core Ceres::ceres)

# The denoiser's network (LibTorch) stays private: torch headers are included only by
# src/network_module.cc, src/network_eigen.cc, src/denoiser.cc and src/training.cc.
target_link_libraries(toch_filter PRIVATE ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json)
