#pragma once

/// The articulated hand: MANO's kinematic tree, linear blend skinning with shape blend shapes and
/// optional pose-corrective blend shapes, and MANO's 21 keypoints.
///
/// A model is read from a `.tochhand` file (docs/HAND_MODEL_FORMAT.md): the embedded default,
/// converted from the MIT-licensed WebXR generic hand, or a user's own MANO file imported with
/// `toch hand import-mano`. The equations are MANO's:
///
///   v_shaped = v_template + S·β (+ P·vec(R(θ) − I))
///   J        = J_reg · v_shaped
///   G_0 = [R(θ_0) | J_0],   G_k = G_parent(k) · [R(θ_k) | J_k − J_parent(k)]
///   v        = Σ_k w_k · G_k · [I | −J_k] · v_shaped + trans
///
/// Models describe a right hand. A left hand is the right hand mirrored in x (`Mirrored` in
/// hand_params.h): posed as a right hand, then mirrored back with the triangle winding reversed,
/// so that its surface still faces outwards.

#include <array>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "toch/core/hand_params.h"
#include "toch/core/mesh.h"

namespace toch {

/// A hand model file that cannot be read or breaks the format's rules. The message names the file
/// and the record.
class HandModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The arrays of a model, as stored in its file.
struct HandModelData {
  /// `V x 3` rest vertices of the right hand (zero pose, zero shape), metres: the canonical
  /// template.
  Points3f v_template;
  /// `F x 3` triangles, counter-clockwise from outside, forming a closed surface.
  Faces faces;
  /// `V x 16` skinning weights; rows sum to 1.
  Eigen::MatrixXd weights;
  /// Parent of each joint, -1 for the wrist.
  std::array<int, kNumJoints> parents{};
  /// `3V x 10` shape blend shapes; row `3v + a` is coordinate `a` of vertex `v`.
  Eigen::MatrixXd shapedirs;
  /// `16 x V`: the rest joints from the shaped vertices.
  Eigen::MatrixXd joint_regressor;
  /// `5 x V`: the fingertips (thumb, index, middle, ring, pinky) from the posed vertices.
  Eigen::MatrixXd tip_regressor;
  /// `3V x 135` pose-corrective blend shapes, or empty.
  Eigen::MatrixXd posedirs;
  /// `45`: MANO's mean articulation (joints 1-15, axis-angle), which MANO adds to a pose given
  /// in its mean pose space (`flat_hand_mean = False`); empty when the model has none.
  Eigen::VectorXd hands_mean;
  /// `K x 45` (1 <= K <= 45): MANO's PCA basis of the articulation, one component per row
  /// (`articulation = pca · hands_components[:k]`); empty when the model has none.
  Eigen::MatrixXd hands_components;
  /// Provenance and licence text, possibly empty.
  std::string source;
  std::string license;
};

/// The posed hand.
struct PosedHand {
  /// `V x 3` vertices in the template's order, metres.
  Points3f vertices;
  /// The 21 keypoints in MANO's order: the 16 joints, then the tips of thumb, index, middle, ring
  /// and pinky.
  Eigen::Matrix<double, kNumKeypoints, 3, Eigen::RowMajor> keypoints;
};

class HandModel {
 public:
  /// Validates `data` (shapes, index ranges, weight sums, parent order). Throws `HandModelError`
  /// naming `origin`.
  HandModel(HandModelData data, const std::string& origin);

  /// Reads a `.tochhand` file. Throws `HandModelError`.
  static HandModel FromFile(const std::filesystem::path& path);
  /// Parses the bytes of a `.tochhand` file; `origin` names it in errors.
  static HandModel FromBytes(const std::vector<unsigned char>& bytes, const std::string& origin);
  /// The embedded default hand (converted from the WebXR generic hand; MIT licence).
  static const HandModel& Default();

  /// Poses the hand. A left hand is mirrored (see the file comment).
  PosedHand Pose(const HandParams& params) const;

  /// The posed hand as a mesh with the template's topology (winding reversed for a left hand).
  Mesh PosedMesh(const HandParams& params) const;

  /// The same hand expressed in another frame: `params` pose a hand in frame `old`, the result
  /// poses the identical surface in frame `new`, `v_new = new_T_old · v_old`. Only the global
  /// orientation and the translation change. The wrist joint `J_0` depends on the shape, so the
  /// translation does too: `trans' = R·(J_0 + trans) + t − J_0`, `θ_0' = log(R·exp(θ_0))`.
  /// For a left hand, the mirrored right hand is transformed by the mirrored transform.
  HandParams Transformed(const HandParams& params, const Eigen::Isometry3d& new_T_old) const;

  /// The canonical template of a side: the rest vertices of the right hand, mirrored for a left.
  Mesh Template(Side side = Side::kRight) const;

  /// The rest wrist joint `J_0(β)` of the right hand, metres: where the posed wrist sits before
  /// `trans` is added (MANO's convention; for a left hand, mirror it in x).
  Eigen::Vector3d RestWrist(const std::array<double, kNumBetas>& betas) const;

  const HandModelData& data() const { return data_; }
  int num_vertices() const { return static_cast<int>(data_.v_template.rows()); }

 private:
  PosedHand PoseRight(const HandParams& right) const;

  HandModelData data_;
};

/// Writes `data` as a `.tochhand` v1 file. Throws `HandModelError`.
void WriteHandModel(const std::filesystem::path& path, const HandModelData& data);

}  // namespace toch
