#pragma once

/// The msgpack codec of wire v1 (revision 1.2, docs/PROTOCOL.md), with strict validation.
///
/// Contract:
/// - `Encode(m)` writes one msgpack map with short string keys and `v = kWireVersion`. It does not
///   validate: when `Validate(m)` returns an error, `Decode*(Encode(m))` returns that same error
///   (reason and field).
/// - `Decode*(bytes)` never throws and never crashes, whatever the bytes. It returns either a
///   message that passes `Validate()` or a `DecodeError` naming the reason and the field. Parsing
///   (types, lengths, keys) comes first, then `Validate()`.
/// - Round trip: for every valid `m`, `Decode*(Encode(m)) == m` exactly (doubles travel as float64,
///   mesh vertices as float32, which `Mesh` stores), except that the quaternion comes back divided
///   by its norm.
/// - Keys that v1 does not define are ignored, so that optional keys can be added without a new
///   version. A duplicate key is an error.
/// - A frame's hand may come in any of revision 1.1's forms (`pose` in either pose space, `pca`
///   with `global_orient`, `rotmats`; `trans` at MANO's origin or the wrist) and its object as
///   `q_wxyz` + `t` or `T`, or not at all. `DecodeFrame` converts them once (mano_forms.h), with
///   the hand model of the frame's side whose `hands_mean`, `hands_components` and wrist they
///   need (a `HandSet`), to the one
///   internal form: `FrameMsg` with flat-space `pose`, MANO's `trans` and `q_wxyz` + `t`. That is
///   the form `Encode` writes, so the round trip holds for it.
/// - A frame's hand may also come as 21 keypoints (in MANO's or MediaPipe's order, with
///   confidences) or as the vertices of the side's hand model (revision 1.2). Turning those into
///   parameters is stateful (a warm start, a shape estimated then held), so the codec keeps them as
///   `FrameMsg::observation`, the keypoints moved to MANO's order (keypoint_order.h), and a
///   per-stream stage fits them (filter/hand_observation_fitter.h). The vertex count is checked
///   against the side's model while parsing (`wrong_length`), the other rules in `Validate`.
/// - A refined hand carries, besides its parameters, its keypoints (in the frame's order) and
///   vertices when present; `DecodeRefined` reads them back.

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

#include "toch/core/hand_model.h"
#include "toch/core/hand_set.h"
#include "toch/transports/messages.h"

namespace toch::transports {

/// A quaternion whose norm is further than this from 1 is rejected; a nearer one is normalised.
inline constexpr double kQuaternionNormTolerance = 1e-3;
/// A rotation matrix `R` (in `hand.rotmats`, or the upper-left block of `obj.T`) is rejected when
/// an entry of `RᵀR − I` is further than this from 0, or `det R < 0`; a nearer one is projected
/// onto the nearest rotation. The last row of `obj.T` must be 0 0 0 1 within this too.
inline constexpr double kRotationTolerance = 1e-3;
/// The largest translation accepted, metres along any axis (`hand.trans`, `obj.t`, the translation
/// of `obj.T`): a tracker's world is a room, and a value past this is a unit error or garbage,
/// which would poison the stream's filters.
inline constexpr double kMaxTranslationM = 1e4;
/// The largest pose angle (radians) and shape coefficient accepted (`hand.pose`, `hand.betas`):
/// MANO's are within a few units.
inline constexpr double kMaxPoseRad = 100.0;
inline constexpr double kMaxBeta = 100.0;
/// Most PCA coefficients in `hand.pca` (MANO's 45 articulation components).
inline constexpr std::size_t kMaxPcaCoefficients = 45;
/// Most vertices a refined hand may carry (a hand model has a few thousand at most).
inline constexpr std::size_t kMaxHandVertices = 100'000;
/// Longest stream id, object id or rejection-reason name, bytes.
inline constexpr std::size_t kMaxIdBytes = 256;
/// Most vertices and faces an `object` message may carry.
inline constexpr std::size_t kMaxObjectVertices = 1'000'000;
inline constexpr std::size_t kMaxObjectFaces = 2'000'000;
/// Most entries in `StatsMsg::rejected`.
inline constexpr std::size_t kMaxRejectReasons = 64;
/// Deepest nesting of containers in a payload (v1 itself uses 3).
inline constexpr std::size_t kMaxNestingDepth = 8;

/// Why a payload was rejected. Each has a stable name (`DecodeReasonName`) used in logs and in the
/// `rejected` counts of `StatsMsg`.
enum class DecodeReason {
  /// Not msgpack, truncated, trailing bytes, or beyond the parser's limits (nesting depth,
  /// container sizes): "malformed".
  kMalformed,
  /// `v` is not `kWireVersion`: "bad_version".
  kBadVersion,
  /// A required key is absent: "missing_key".
  kMissingKey,
  /// A map holds the same key twice: "duplicate_key".
  kDuplicateKey,
  /// A value (or a map key) has the wrong msgpack type: "wrong_type".
  kWrongType,
  /// A fixed-length array has another length: "wrong_length".
  kWrongLength,
  /// A float is NaN or infinite: "non_finite".
  kNonFinite,
  /// A quaternion's norm is more than `kQuaternionNormTolerance` away from 1: "bad_quaternion".
  kBadQuaternion,
  /// A stream, object or reason id is empty: "empty_id".
  kEmptyId,
  /// A `side`, `status`, `pose_space`, `trans_origin` or `keypoint_order` string is not one of
  /// its names: "bad_enum".
  kBadEnum,
  /// A string or variable-length array exceeds its limit: "oversize".
  kOversize,
  /// A number is outside its range (a translation or point past `kMaxTranslationM`, a pose angle or
  /// shape coefficient past `kMaxPoseRad` or `kMaxBeta`, a confidence outside [0, 1] or too few
  /// keypoints observed to place a hand, negative latency, unordered percentiles, face
  /// index past the vertex count, integer overflow, float32 overflow): "out_of_range".
  kOutOfRange,
  /// `obj.T` is not a rigid transform (rotation block not orthonormal with determinant +1 within
  /// `kRotationTolerance`, or last row not 0 0 0 1): "not_rigid".
  kNotRigid,
  /// A matrix of `hand.rotmats` is not a rotation within `kRotationTolerance`: "bad_rotation".
  kBadRotation,
  /// The hand model cannot honour the frame's form (`pose_space` "mean" without `hands_mean`,
  /// `pca` without enough `hands_components`): "unsupported".
  kUnsupported,
};

inline constexpr int kNumDecodeReasons = static_cast<int>(DecodeReason::kUnsupported) + 1;

/// The stable snake_case name of a reason, e.g. "missing_key".
std::string_view DecodeReasonName(DecodeReason reason);

/// A rejected payload.
struct DecodeError {
  DecodeReason reason = DecodeReason::kMalformed;
  /// The offending field as a path from the root map, e.g. `hand.pose[7]`; empty for the payload
  /// as a whole.
  std::string field;
  /// A sentence a user can act on; it names the field, the value where there is one, and the rule.
  std::string message;
};

/// Either a valid message or the reason it is not one.
template <typename T>
class [[nodiscard]] DecodeResult {
 public:
  // Implicit, so that a decoder returns either a message or an error as it is.
  // NOLINTNEXTLINE(google-explicit-constructor)
  DecodeResult(T value) : result_(std::move(value)) {}
  // NOLINTNEXTLINE(google-explicit-constructor)
  DecodeResult(DecodeError error) : result_(std::move(error)) {}

  bool ok() const { return result_.index() == 0; }
  explicit operator bool() const { return ok(); }

  /// Precondition: `ok()`.
  const T& value() const& { return std::get<T>(result_); }
  /// Precondition: `ok()`.
  T&& value() && { return std::get<T>(std::move(result_)); }
  /// Precondition: `!ok()`.
  const DecodeError& error() const { return std::get<DecodeError>(result_); }

 private:
  std::variant<T, DecodeError> result_;
};

/// The semantic rules of v1 on a message already in memory: finite floats, unit quaternion (within
/// the tolerance), non-empty ids within `kMaxIdBytes`, sizes within their limits, ranges. The
/// decoders apply exactly these after parsing. Returns the first rule broken, or `std::nullopt`.
std::optional<DecodeError> Validate(const FrameMsg& msg);
std::optional<DecodeError> Validate(const RefinedMsg& msg);
std::optional<DecodeError> Validate(const StatsMsg& msg);
std::optional<DecodeError> Validate(const ReadyMsg& msg);
std::optional<DecodeError> Validate(const ObjectMsg& msg);

/// The msgpack payload of a message (without the topic).
std::string Encode(const FrameMsg& msg);
std::string Encode(const RefinedMsg& msg);
std::string Encode(const StatsMsg& msg);
std::string Encode(const ReadyMsg& msg);
std::string Encode(const ObjectMsg& msg);

/// Parses and validates one payload of the named topic. Never throws. A frame's hand is converted
/// with the model of its side in `hands` (the embedded default without one).
DecodeResult<FrameMsg> DecodeFrame(std::string_view bytes);
DecodeResult<FrameMsg> DecodeFrame(std::string_view bytes, const HandSet& hands);
DecodeResult<RefinedMsg> DecodeRefined(std::string_view bytes);
DecodeResult<StatsMsg> DecodeStats(std::string_view bytes);
DecodeResult<ReadyMsg> DecodeReady(std::string_view bytes);
DecodeResult<ObjectMsg> DecodeObject(std::string_view bytes);

}  // namespace toch::transports
