#include "toch/filter/hand_observation_fitter.h"

#include <stdexcept>

namespace toch::filter {

HandObservationFitter::HandObservationFitter(const HandSet& hands,
                                             const KeypointFitterOptions& options)
    : hands_(hands), options_(options) {
  if (Status s = options_.Validate(); !s.ok()) throw std::invalid_argument(s.message());
}

HandObservationFitter::~HandObservationFitter() = default;

HandParams HandObservationFitter::Fit(const HandObservation& observation, Side side,
                                      const std::array<double, kNumBetas>& betas) {
  std::unique_ptr<KeypointFitter>& fitter = fitters_[side == Side::kLeft ? 1 : 0];
  if (!fitter) fitter = std::make_unique<KeypointFitter>(hands_.For(side), options_);
  if (observation.shape_given) fitter->SetShape(betas);
  if (observation.kind == HandObservation::Kind::kVertices) {
    return fitter->FitVertices(observation.vertices, side).params;
  }
  KeypointObservation keypoints;
  keypoints.positions = observation.keypoints;
  keypoints.confidence = observation.confidence;
  keypoints.side = side;
  return fitter->Fit(keypoints).params;
}

void HandObservationFitter::Reset() {
  for (std::unique_ptr<KeypointFitter>& fitter : fitters_) {
    if (fitter) fitter->Reset();
  }
}

}  // namespace toch::filter
