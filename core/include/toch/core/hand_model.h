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
/// Sides. A file describes one side (`HandModelData::side`): a right hand (the embedded default,
/// MANO_RIGHT.pkl) or a left hand (MANO_LEFT.pkl, whose arrays are MANO's own left model, not
/// the mirrored right one). A `HandModel` keeps the exact right form of its file
/// (`Mirrored(data)` for a left file, see below) and remembers the file's side, `native_side()`:
///
/// - a hand of the native side poses exactly as MANO's equations applied to the file's arrays;
/// - a hand of the other side is the native hand mirrored in x: its parameters mirrored in
///   (`Mirrored` in hand_params.h), posed, and its vertices mirrored back with the triangle
///   winding reversed, so that its surface still faces outwards.
///
/// Both sides are always accepted: a right model poses a left hand by mirroring, and a left model
/// a right hand. Only the native side is the user's own model of that side.
///
/// All posing goes through the right form: a left hand `p` is `Mirror(PoseRight(Mirrored(p)))`.
/// For a left file this equals MANO's equations on the left arrays exactly (up to rounding),
/// because `Mirrored(data)` maps each term of the equations to its mirror image: with the mirror
/// `M = diag(s) = diag(−1, 1, 1)`, `R(Mirrored θ) = M R(θ) M`, so entry `(i, j)` of `R − I` gets
/// the sign `s_i s_j` and the pose blend shapes are re-signed to match.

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
  /// The side the arrays describe (the `side` record; a file without it is a right hand).
  Side side = Side::kRight;
  /// `V x 3` rest vertices of the hand of `side` (zero pose, zero shape), metres. The right
  /// form's is the canonical template.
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

/// The same model seen in the mirror `x → −x`, exactly: the side flips; `v_template`'s x is
/// negated and the triangle winding reversed; `shapedirs`' x rows are negated; `posedirs` row
/// `(v, a)`, column `(k, i, j)` (the entry `(i, j)` of `R_k − I`) gets the sign `s_a·s_i·s_j`
/// with `s = (−1, 1, 1)`; `hands_mean` and each row of `hands_components` become `(x, −y, −z)`
/// per joint; the weights, parents and regressors are unchanged. Posing the result with
/// `Mirrored(params)` gives the mirror image of posing `data` with `params`. Every change is a
/// negation or a swap, so `Mirrored(Mirrored(d))` equals `d` bit for bit. The right form of a
/// left model is `Mirrored(left)`.
HandModelData Mirrored(const HandModelData& data);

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
  /// Validates `data` (shapes, index ranges, weight sums, parent order, side) as it describes its
  /// side, then keeps its right form. Throws `HandModelError` naming `origin`.
  HandModel(HandModelData data, const std::string& origin);

  /// Reads a `.tochhand` file. Throws `HandModelError`.
  static HandModel FromFile(const std::filesystem::path& path);
  /// Parses the bytes of a `.tochhand` file; `origin` names it in errors.
  static HandModel FromBytes(const std::vector<unsigned char>& bytes, const std::string& origin);
  /// The embedded default hand (converted from the WebXR generic hand; MIT licence).
  static const HandModel& Default();

  /// Poses the hand of `params.side`: exactly MANO's equations on the file's arrays for the
  /// native side, the mirrored native hand for the other (see the file comment).
  PosedHand Pose(const HandParams& params) const;

  /// The posed hand as a mesh with the template's topology: the right form's triangles, their
  /// winding reversed for a left hand (so a left file's left hand has the file's own triangles).
  Mesh PosedMesh(const HandParams& params) const;

  /// The same hand expressed in another frame: `params` pose a hand in frame `old`, the result
  /// poses the identical surface in frame `new`, `v_new = new_T_old · v_old`. Only the global
  /// orientation and the translation change. The wrist joint `J_0` depends on the shape, so the
  /// translation does too: `trans' = R·(J_0 + trans) + t − J_0`, `θ_0' = log(R·exp(θ_0))`.
  /// For a left hand, the mirrored right hand is transformed by the mirrored transform.
  HandParams Transformed(const HandParams& params, const Eigen::Isometry3d& new_T_old) const;

  /// The canonical template of a side: the rest vertices of the right form, mirrored for a left
  /// hand (for a left file, its own template and triangles).
  Mesh Template(Side side = Side::kRight) const;

  /// The rest wrist joint `J_0(β)` of the right form, metres: where the posed wrist sits before
  /// `trans` is added (MANO's convention; for a left hand, mirror it in x).
  Eigen::Vector3d RestWrist(const std::array<double, kNumBetas>& betas) const;

  /// The right form of the file's arrays (`data().side` is always `kRight`): the file's own for a
  /// right file, `Mirrored(file)` for a left one. The canonical template, the mean pose and the
  /// PCA basis that the rest of toch reads are this form's, mirrored for a left hand.
  const HandModelData& data() const { return data_; }
  /// The side the file describes, whose hands MANO's equations pose from the file's own arrays.
  Side native_side() const { return native_side_; }
  int num_vertices() const { return static_cast<int>(data_.v_template.rows()); }

 private:
  PosedHand PoseRight(const HandParams& right) const;

  HandModelData data_;
  Side native_side_ = Side::kRight;
};

/// Writes `data` as a `.tochhand` v1 file, with a `side` record when `data.side` is left (a file
/// without one is a right hand, so right files are unchanged). Throws `HandModelError`.
void WriteHandModel(const std::filesystem::path& path, const HandModelData& data);

}  // namespace toch
