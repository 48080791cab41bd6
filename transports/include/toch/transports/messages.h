#pragma once

/// The messages of wire v1, as plain value structs.
///
/// Each struct is what one ZeroMQ payload of its topic carries once decoded (`codec.h`); the byte
/// layout is written up in `docs/PROTOCOL.md`. Units are metres, radians and nanoseconds; frames
/// are in the names. A decoded message has passed `Validate()` in `codec.h`: every float is
/// finite, quaternions are unit, ids are non-empty.

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>

#include <Eigen/Geometry>

#include "toch/core/hand_observation.h"
#include "toch/core/hand_params.h"
#include "toch/core/mesh.h"

namespace toch::transports {

/// The value of the version key `v` that this library writes and reads.
inline constexpr int kWireVersion = 1;

/// ZeroMQ topics (the first frame of each multipart message).
inline constexpr std::string_view kFrameTopic = "frame";
inline constexpr std::string_view kRefinedTopic = "refined";
inline constexpr std::string_view kStatsTopic = "stats";
inline constexpr std::string_view kObjectTopic = "object";
/// The service's announcement that it is up (revision 1.3), published at start and then once
/// per stats interval.
inline constexpr std::string_view kReadyTopic = "ready";

/// A rigid object at one instant, in the tracker's world frame.
struct ObjectPose {
  /// The object's id, as registered (an `ObjectMsg` or the refiner's configuration). Non-empty.
  std::string id;
  /// Rotation of `T_world_object` as a unit quaternion in the order w, x, y, z.
  std::array<double, 4> q_wxyz{1.0, 0.0, 0.0, 0.0};
  /// Translation of `T_world_object`, metres: `p_world = R(q_wxyz) * p_obj + t`.
  std::array<double, 3> t{};
};

/// `T_world_object` of `pose`, the quaternion normalised: the one conversion from the wire's pose.
Eigen::Isometry3d ToIsometry(const ObjectPose& pose);

/// Topic `frame`: one tracked hand and the object it handles, from one stream at one instant.
/// The hand and the object are in their internal form, whatever form the tracker sent (codec.h).
/// A hand sent as keypoints or vertices (revision 1.2) is kept as that `observation`: turning it
/// into parameters is stateful, per stream (filter/hand_observation_fitter.h).
struct FrameMsg {
  /// The stream (one tracked hand-object pair) this frame belongs to. Non-empty.
  std::string stream;
  /// Sequence number within the stream, increasing by one per frame at the sender.
  std::uint64_t seq = 0;
  /// Capture time, nanoseconds on the tracker's clock.
  std::int64_t t_ns = 0;
  /// The tracked hand in the world frame (MANO convention: flat-space `pose`, `trans` in metres
  /// added to the skinned vertices). With an `observation`, only `side` and, when the
  /// observation's `shape_given`, `betas` are set; `pose` and `trans` are zero.
  HandParams hand;
  /// The hand's keypoints or vertices, when the tracker sent those instead of parameters.
  std::optional<HandObservation> observation;
  /// Whether the answer carries the refined hand's vertices (always for a vertex observation).
  bool return_vertices = false;
  /// The object's pose `T_world_object`. Its `id` is empty when the frame carries no object (the
  /// refiner then passes the hand through); every other field is then unused.
  ObjectPose object;

  bool has_object() const { return !object.id.empty(); }
};

/// What the refiner did with a frame.
enum class RefineStatus {
  /// The hand was corrected by the network and the fit.
  kRefined,
  /// Not corrected: the tracker's hand during warm-up, or, for a frame with no object or an
  /// unknown one, the tracker's hand smoothed in the world frame.
  kPassthrough,
  /// A correction was attempted but fell short (fit not converged, time budget spent); the hand is
  /// the best available estimate.
  kDegraded,
};

/// "refined", "passthrough" or "degraded".
std::string_view RefineStatusName(RefineStatus status);
/// Parses the names above; anything else is `std::nullopt`.
std::optional<RefineStatus> ParseRefineStatus(std::string_view name);

inline constexpr int kNumFingers = 5;

/// Which parts of the corrected hand touch the object.
struct ContactState {
  /// Number of hand points labelled in contact (TOCH's contact correspondences).
  std::uint32_t num_points = 0;
  /// True when any part of the hand, palm included, touches the object.
  bool in_contact = false;
  /// Per finger, in the order thumb, index, middle, ring, pinky.
  std::array<bool, kNumFingers> fingers{};
};

/// Wall-clock time spent in each stage of the refiner on one frame, nanoseconds. Each is >= 0.
struct StageLatenciesNs {
  /// Decoding and validating the payload.
  std::int64_t decode_ns = 0;
  /// Waiting in the stream's queue for its worker (revision 1.3; 0 from older senders).
  std::int64_t queue_ns = 0;
  /// Computing the TOCH field (ray casts against the object).
  std::int64_t field_ns = 0;
  /// The network's denoising step.
  std::int64_t network_ns = 0;
  /// The warm-started hand fit.
  std::int64_t fit_ns = 0;
  /// From the frame's receipt off the socket to the publication of the result: decoding,
  /// queueing and every stage.
  std::int64_t total_ns = 0;
};

/// Topic `refined`: the corrected hand for one received frame.
struct RefinedMsg {
  /// Echoed from the frame.
  std::string stream;
  /// Echoed from the frame.
  std::uint64_t seq = 0;
  /// Echoed from the frame, nanoseconds on the tracker's clock.
  std::int64_t t_ns = 0;
  /// The corrected hand in the world frame.
  HandParams hand;
  /// The corrected hand's 21 keypoints in MANO's order, metres, world frame: present when the
  /// frame came as keypoints. They go on the wire in `keypoint_order`, the frame's own.
  std::optional<Keypoints> keypoints;
  KeypointOrder keypoint_order = KeypointOrder::kMano;
  /// The corrected hand's vertices (`V x 3`, the hand model's topology), metres, world frame:
  /// present when the frame came as vertices or asked for them (`FrameMsg::return_vertices`).
  std::optional<Points3f> vertices;
  /// Contact between the corrected hand and the object.
  ContactState contact;
  RefineStatus status = RefineStatus::kPassthrough;
  /// Why the frame was not refined (revision 1.3; empty for `kRefined`): for `kPassthrough`
  /// "warmup", "no_object", "unknown_object", "stream_limit" or "one_euro"; for `kDegraded`
  /// "budget_exhausted" or "diverged".
  std::string reason;
  StageLatenciesNs latency;
};

/// Order statistics of one stage's latency over a window, nanoseconds.
/// Invariant: `0 <= p50_ns <= p90_ns <= p99_ns <= max_ns`.
struct LatencyPercentilesNs {
  std::int64_t p50_ns = 0;
  std::int64_t p90_ns = 0;
  std::int64_t p99_ns = 0;
  std::int64_t max_ns = 0;
};

/// Latency percentiles for each stage named in `StageLatenciesNs`.
struct StageLatencyPercentiles {
  LatencyPercentilesNs decode;
  LatencyPercentilesNs queue;
  LatencyPercentilesNs field;
  LatencyPercentilesNs network;
  LatencyPercentilesNs fit;
  LatencyPercentilesNs total;
};

/// Topic `stats`: the refiner's counters over one window (published about once a second).
struct StatsMsg {
  /// End of the window, nanoseconds on the refiner's clock.
  std::int64_t t_ns = 0;
  /// Length of the window, nanoseconds. Positive.
  std::int64_t window_ns = 0;
  /// Messages received in the window, rejected ones included.
  std::uint64_t received = 0;
  /// Refined messages published in the window.
  std::uint64_t published = 0;
  /// Messages rejected in the window, keyed by reason name (`docs/PROTOCOL.md`, "Rejection
  /// reasons"); reasons with a zero count may be left out.
  std::map<std::string, std::uint64_t> rejected;
  /// Valid frames taken off the socket but not answered in the window, by reason (revision 1.3):
  /// "superseded" (a newer frame of the stream arrived first, queue policy `latest`),
  /// "queue_full" (policy `all`).
  std::map<std::string, std::uint64_t> dropped;
  /// The streams (revision 1.3): `active` now, and `opened`, `evicted` (idle too long) and
  /// `over_limit` (frames answered without a window because the stream limit was reached) in
  /// the window.
  std::map<std::string, std::uint64_t> streams;
  /// The input socket's counters since the service started (revision 1.3): "received",
  /// "malformed" (not two parts), "other_topic" (a prefix of a subscribed topic), "not_ours"
  /// (frames of streams that another shard serves).
  std::map<std::string, std::uint64_t> socket;
  /// Latency percentiles over the frames published in the window.
  StageLatencyPercentiles latency;
};

/// Topic `ready` (revision 1.3): the service is up, its models loaded. A client that sees it on
/// the output knows that its subscription there works; `instance` changes when the service
/// restarts, so that a client can register its objects again.
struct ReadyMsg {
  /// Nanoseconds on the service's clock.
  std::int64_t t_ns = 0;
  /// Random per process start.
  std::uint64_t instance = 0;
  /// Worker threads.
  std::uint32_t workers = 0;
  /// The queue policy: "latest" or "all".
  std::string queue_policy;
  /// This worker's shard of the stream ids, `index` of `count` (0 of 1: every stream).
  std::uint32_t shard_index = 0;
  std::uint32_t shard_count = 1;
};

/// Topic `object`: registers (or replaces) an object's mesh in-band.
struct ObjectMsg {
  /// The id that frames name in `ObjectPose::id`. Non-empty.
  std::string id;
  /// The mesh in the object's own frame (`p_obj`), metres; at least one face, every index within
  /// the vertex count.
  Mesh mesh;
};

}  // namespace toch::transports
