#pragma once

/// Inverse kinematics of the hand model from 21 observed keypoints, or from the model's own
/// vertices: the parameters of a hand whose keypoints (vertices) best match a tracker's, frame by
/// frame, warm-started from the previous frame.
/// It turns a keypoint tracker's output (MediaPipe's landmarks, a Leap device's joints, a pose
/// estimator's 3D keypoints) into the hand parameters that the refiner works on.
///
/// **Keypoints** are in the hand model's order (`PosedHand::keypoints`, MANO's): the 16 joints
/// (wrist; index, middle, pinky, ring and thumb joints 1–3), then the tips of thumb, index,
/// middle, ring and pinky; metres, in the tracker's world frame. A keypoint's confidence in
/// [0, 1] scales its weight; a confidence of 0 leaves it out.
///
/// **Vertices** (`FitVertices`) are the hand model's `V` vertices in its own topology, metres, in
/// the tracker's world frame; every vertex counts, each with the weight of a keypoint of
/// confidence 1 (`VertexTargetCost`, hand_cost.h, in place of the keypoint term below).
///
/// **The energy** of one frame, over the pose, the shape and the translation:
///
///   E = Σ_k (c_k / σ_k²) ‖p_k(θ, β, t) − x_k‖²              keypoints (`keypoint_sigma_m`)
///     + ‖θ_art − θ_art^{t−1}‖² / σ_t²                          temporal (`temporal_sigma_rad`)
///     + ‖θ_art‖² / σ_r²                                         rest pose (`rest_sigma_rad`)
///     + ‖β‖² / σ_β²                                             shape (`shape_sigma`)
///     + Σ_j h_j(θ_j)² / σ_l² + (θ_j·t_j)² / σ_o²                 anatomy (`limit_sigma_rad`,
///                                                                `off_axis_sigma_rad`)
///
/// with every articulation angle held within ±`articulation_bound_rad`. The anatomy term
/// (`JointLimitCost`, hand_cost.h) holds each joint within the anatomical limits of
/// core/hand_joints.h (`h_j` its excess over them: flexion, and abduction at a digit's base only)
/// and about its anatomical axes (`t_j` its twist axis). With the two pose terms it keeps a finger
/// whose keypoints are missing or noisy where it was, near rest and within its limits, never
/// broken. The
/// temporal term is absent on a stream's first frame, which starts from a rigid alignment of the
/// palm (Kabsch on the wrist and the five finger bases that are observed; on every vertex for a
/// vertex fit).
///
/// **Shape** is estimated over a stream's first `shape_frames` frames and then held, so that the
/// bones keep their lengths; or it is given (`SetShape`) and never estimated.
///
/// A left hand is fitted as the mirror image of a right one (`Mirrored`, hand_params.h).

#include <Eigen/Geometry>
#include <array>
#include <optional>

#include "toch/core/hand_joints.h"
#include "toch/core/hand_model.h"
#include "toch/core/hand_observation.h"
#include "toch/core/status.h"
#include "toch/filter/hand_cost.h"

namespace toch {

struct KeypointFitterOptions {
  /// The keypoints' standard deviation at confidence 1, and the vertices', metres.
  double keypoint_sigma_m = 0.005;
  /// How far a finger joint may turn from one frame to the next, one standard deviation, radians.
  double temporal_sigma_rad = 0.3;
  /// How far a finger joint strays from rest, one standard deviation, radians.
  double rest_sigma_rad = 1.0;
  /// The shape coefficients' standard deviation (unitless).
  double shape_sigma = 1.0;
  /// Frames over which a stream's shape is estimated before it is held (0: never estimated).
  int shape_frames = 10;
  /// How far a joint may pass its anatomical limits, one standard deviation, radians: a stiff
  /// wall.
  double limit_sigma_rad = 0.02;
  /// How far a joint may turn about its twist axis, one standard deviation, radians.
  double off_axis_sigma_rad = 0.05;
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
  /// Fits one frame's vertices (`V x 3`, the model's topology), warm-started likewise; `rms_m` is
  /// over the vertices. Throws `std::invalid_argument` when the count is not the model's or a
  /// vertex is not finite.
  KeypointFitResult FitVertices(const Points3f& vertices, Side side);

  /// Holds the shape at `betas` from now on (a stream that gives its shape).
  void SetShape(const std::array<double, kNumBetas>& betas);
  /// Starts a new stream: no previous frame, the shape estimated again unless it was set.
  void Reset();

  const KeypointFitterOptions& options() const { return options_; }

 private:
  /// The rest pose, with the given shape if any.
  HandBlocks Rest() const;
  /// The rest pose moved rigidly by `rest_to_observed` (about the wrist, as MANO turns a hand):
  /// where a stream's first frame starts.
  HandBlocks RestMoved(const Eigen::Isometry3d& rest_to_observed) const;
  /// Solves the frame's energy with the data term `data` (owned by the problem from now on) from
  /// `blocks`, and keeps the result as the stream's previous frame. Leaves `kinematics` at the
  /// solution. Returns the iterations.
  int Solve(HandKinematics& kinematics, ceres::CostFunction* data, HandBlocks& blocks);

  KeypointFitterOptions options_;
  SkinningModel skinning_;
  JointAxes axes_;
  std::optional<HandBlocks> previous_;
  std::optional<std::array<double, kNumBetas>> given_shape_;
  int frames_ = 0;
};

}  // namespace toch
