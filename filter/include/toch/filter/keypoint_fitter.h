#pragma once

/// Inverse kinematics of the hand model from 21 observed keypoints: the parameters of a hand
/// whose keypoints best match a tracker's, frame by frame, warm-started from the previous frame.
/// It turns a keypoint tracker's output (MediaPipe's landmarks, a Leap device's joints, a pose
/// estimator's 3D keypoints) into the hand parameters that the refiner works on.
///
/// **Keypoints** are in the hand model's order (`PosedHand::keypoints`, MANO's): the 16 joints
/// (wrist; index, middle, pinky, ring and thumb joints 1–3), then the tips of thumb, index,
/// middle, ring and pinky; metres, in the tracker's world frame. A keypoint's confidence in
/// [0, 1] scales its weight; a confidence of 0 leaves it out.
///
/// **The energy** of one frame, over the pose, the shape and the translation:
///
///   E = Σ_k (c_k / σ_k²) ‖p_k(θ, β, t) − x_k‖²              keypoints (`keypoint_sigma_m`)
///     + ‖θ_art − θ_art^{t−1}‖² / σ_t²                          temporal (`temporal_sigma_rad`)
///     + ‖θ_art‖² / σ_r²                                         rest pose (`rest_sigma_rad`)
///     + ‖β‖² / σ_β²                                             shape (`shape_sigma`)
///
/// with every articulation angle held within ±`articulation_bound_rad`. The two pose terms keep
/// a finger whose keypoints are missing or noisy where it was, and near rest, never broken. The
/// temporal term is absent on a stream's first frame, which starts from a rigid alignment of the
/// palm (Kabsch on the wrist and the five finger bases that are observed).
///
/// **Shape** is estimated over a stream's first `shape_frames` frames and then held, so that the
/// bones keep their lengths; or it is given (`SetShape`) and never estimated.
///
/// A left hand is fitted as the mirror image of a right one (`Mirrored`, hand_params.h).

#include <array>
#include <optional>

#include "toch/core/hand_model.h"
#include "toch/core/status.h"
#include "toch/filter/hand_cost.h"

namespace toch {

struct KeypointFitterOptions {
  /// The keypoints' standard deviation at confidence 1, metres.
  double keypoint_sigma_m = 0.005;
  /// How far a finger joint may turn from one frame to the next, one standard deviation, radians.
  double temporal_sigma_rad = 0.3;
  /// How far a finger joint strays from rest, one standard deviation, radians.
  double rest_sigma_rad = 1.0;
  /// The shape coefficients' standard deviation (unitless).
  double shape_sigma = 1.0;
  /// Frames over which a stream's shape is estimated before it is held (0: never estimated).
  int shape_frames = 10;
  /// Bound on every articulation angle (axis-angle component), radians.
  double articulation_bound_rad = 1.8;
  /// Solver iterations on a stream's first frame and on the frames after it.
  int first_max_iterations = 100;
  int warm_max_iterations = 10;

  /// Names the first option out of range.
  Status Validate() const;
};

/// One frame's observation.
struct KeypointObservation {
  Keypoints positions = Keypoints::Zero();
  /// In [0, 1]; 0 leaves a keypoint out.
  KeypointWeights confidence = UniformKeypointWeights(1.0);
  Side side = Side::kRight;
};

struct KeypointFitResult {
  HandParams params;
  /// Root mean square distance of the observed keypoints (confidence > 0) to the fitted ones,
  /// metres.
  double rms_m = 0.0;
  int iterations = 0;
};

class KeypointFitter {
 public:
  /// Throws `std::invalid_argument` for invalid options. Precondition: `model` outlives the
  /// fitter.
  explicit KeypointFitter(const HandModel& model, const KeypointFitterOptions& options = {});

  /// Fits one frame, warm-started from the previous one of the stream. Throws
  /// `std::invalid_argument` when fewer than 3 of the palm keypoints (the wrist and the five finger
  /// bases) or fewer than 4 keypoints in all have a confidence above 0, when a confidence is
  /// outside [0, 1], or when a position is not finite.
  KeypointFitResult Fit(const KeypointObservation& observation);

  /// Holds the shape at `betas` from now on (a stream that gives its shape).
  void SetShape(const std::array<double, kNumBetas>& betas);
  /// Starts a new stream: no previous frame, the shape estimated again unless it was set.
  void Reset();

  const KeypointFitterOptions& options() const { return options_; }

 private:
  KeypointFitterOptions options_;
  SkinningModel skinning_;
  std::optional<HandBlocks> previous_;
  std::optional<std::array<double, kNumBetas>> given_shape_;
  int frames_ = 0;
};

}  // namespace toch
