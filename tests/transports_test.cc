// Tests of toch::transports: the wire v1 codec (round trips, every validation rule, fuzzed input)
// and the ZeroMQ endpoints over real sockets.
//
// Wire-level cases are built with a small msgpack writer of this file (`Value`), written from
// docs/PROTOCOL.md rather than from the codec, so that the tests also pin the documented layout.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <variant>
#include <vector>
#include <zmq.hpp>

#include "toch/core/hand_observation.h"
#include "toch/core/hand_params.h"
#include "toch/core/keypoint_order.h"
#include "toch/core/mano_forms.h"
#include "toch/transports/codec.h"
#include "toch/transports/messages.h"
#include "toch/transports/zmq_endpoints.h"

namespace toch::transports {
namespace {

constexpr std::uint64_t kSeed = 20220823;
constexpr int kNumRoundTripTrials = 1000;
constexpr int kNumRandomByteTrials = 10000;
constexpr int kNumMutationTrials = 10000;
constexpr std::size_t kMaxRandomBytes = 256;
constexpr int kMaxMutationsPerTrial = 4;
/// The decoder divides the quaternion by its norm; a unit one may move by a few ulps.
constexpr double kQuaternionRoundTripTolerance = 1e-15;
/// Publishing attempts while waiting for a subscription to reach the publisher.
constexpr int kMaxJoinAttempts = 500;
constexpr std::chrono::milliseconds kJoinPollTimeout{10};
constexpr std::chrono::milliseconds kReceiveTimeout{2000};
constexpr int kNumStreamedFrames = 100;

// ---------------------------------------------------------------------------------------------
// A msgpack value and its writer. Maps keep their order and may repeat keys, so that invalid
// payloads can be written too.

struct Value;
using Array = std::vector<Value>;
using Map = std::vector<std::pair<std::string, Value>>;

// Bytes that are already msgpack, written as they are.
struct Raw {
  std::string bytes;
};

struct Value {
  std::variant<std::nullptr_t, bool, std::int64_t, std::uint64_t, double, float, std::string, Array,
               Map, Raw>
      v;
};

Value Nil() { return Value{nullptr}; }
Value Bool(bool b) { return Value{b}; }
Value Int(std::int64_t i) { return Value{i}; }
Value Uint(std::uint64_t u) { return Value{u}; }
Value F64(double d) { return Value{d}; }
Value F32(float f) { return Value{f}; }
Value Str(std::string s) { return Value{std::move(s)}; }

template <typename T, std::size_t N>
Value Doubles(const std::array<T, N>& values) {
  Array array;
  for (T x : values) array.push_back(F64(x));
  return Value{std::move(array)};
}

void PutBigEndian(std::string& out, std::uint64_t bits, int num_bytes) {
  for (int i = num_bytes - 1; i >= 0; --i) out += static_cast<char>((bits >> (8 * i)) & 0xff);
}

// Writes `value` with the widest form of each type (valid msgpack, though not the shortest).
void Pack(const Value& value, std::string& out) {
  struct Visitor {
    std::string& out;
    void operator()(std::nullptr_t) { out += '\xc0'; }
    void operator()(bool b) { out += b ? '\xc3' : '\xc2'; }
    void operator()(std::int64_t i) {
      out += '\xd3';
      PutBigEndian(out, static_cast<std::uint64_t>(i), 8);
    }
    void operator()(std::uint64_t u) {
      out += '\xcf';
      PutBigEndian(out, u, 8);
    }
    void operator()(double d) {
      std::uint64_t bits = 0;
      std::memcpy(&bits, &d, sizeof(bits));
      out += '\xcb';
      PutBigEndian(out, bits, 8);
    }
    void operator()(float f) {
      std::uint32_t bits = 0;
      std::memcpy(&bits, &f, sizeof(bits));
      out += '\xca';
      PutBigEndian(out, bits, 4);
    }
    void operator()(const std::string& s) {
      out += '\xdb';
      PutBigEndian(out, s.size(), 4);
      out += s;
    }
    void operator()(const Array& array) {
      out += '\xdd';
      PutBigEndian(out, array.size(), 4);
      for (const Value& element : array) Pack(element, out);
    }
    void operator()(const Raw& raw) { out += raw.bytes; }
    void operator()(const Map& map) {
      out += '\xdf';
      PutBigEndian(out, map.size(), 4);
      for (const auto& [key, element] : map) {
        (*this)(key);
        Pack(element, out);
      }
    }
  };
  std::visit(Visitor{out}, value.v);
}

std::string Pack(const Value& value) {
  std::string out;
  Pack(value, out);
  return out;
}

// The value under `path` (keys separated by '.'), which must exist.
Value& At(Value& root, const std::string& path) {
  Value* node = &root;
  std::size_t begin = 0;
  while (begin <= path.size()) {
    const std::size_t end = std::min(path.find('.', begin), path.size());
    const std::string key = path.substr(begin, end - begin);
    Map& map = std::get<Map>(node->v);
    auto it = std::find_if(map.begin(), map.end(), [&](const auto& kv) { return kv.first == key; });
    if (it == map.end()) throw std::out_of_range("no key " + path);
    node = &it->second;
    begin = end + 1;
  }
  return *node;
}

// Removes the key at `path`.
void Erase(Value& root, const std::string& path) {
  const std::size_t dot = path.rfind('.');
  Value& parent = dot == std::string::npos ? root : At(root, path.substr(0, dot));
  const std::string key = dot == std::string::npos ? path : path.substr(dot + 1);
  Map& map = std::get<Map>(parent.v);
  map.erase(std::remove_if(map.begin(), map.end(), [&](const auto& kv) { return kv.first == key; }),
            map.end());
}

// ---------------------------------------------------------------------------------------------
// Messages as the protocol document lays them out.

Value HandValue(const HandParams& hand) {
  return Value{Map{{"side", Str(std::string(SideName(hand.side)))},
                   {"pose", Doubles(hand.pose)},
                   {"betas", Doubles(hand.betas)},
                   {"trans", Doubles(hand.trans)}}};
}

Value FrameValue(const FrameMsg& m) {
  return Value{Map{{"v", Uint(1)},
                   {"stream", Str(m.stream)},
                   {"seq", Uint(m.seq)},
                   {"t_ns", Int(m.t_ns)},
                   {"hand", HandValue(m.hand)},
                   {"obj", Value{Map{{"id", Str(m.object.id)},
                                     {"q_wxyz", Doubles(m.object.q_wxyz)},
                                     {"t", Doubles(m.object.t)}}}}}};
}

Value RefinedValue(const RefinedMsg& m) {
  Array fingers;
  for (bool finger : m.contact.fingers) fingers.push_back(Bool(finger));
  Map latency{{"decode", Int(m.latency.decode_ns)},
              {"queue", Int(m.latency.queue_ns)},
              {"field", Int(m.latency.field_ns)},
              {"net", Int(m.latency.network_ns)},
              {"fit", Int(m.latency.fit_ns)},
              {"total", Int(m.latency.total_ns)}};
  Map root{{"v", Uint(1)},
                   {"stream", Str(m.stream)},
                   {"seq", Uint(m.seq)},
                   {"t_ns", Int(m.t_ns)},
                   {"hand", HandValue(m.hand)},
                   {"contact", Value{Map{{"n", Uint(m.contact.num_points)},
                                         {"any", Bool(m.contact.in_contact)},
                                         {"fingers", Value{fingers}}}}},
                   {"status", Str(std::string(RefineStatusName(m.status)))},
                   {"lat_ns", Value{latency}}};
  if (!m.reason.empty()) root.emplace_back("reason", Str(m.reason));
  return Value{root};
}

/// A `refined` message as revision 1.2 wrote it: without `reason` and `lat_ns.queue`.
Value RefinedValue12(const RefinedMsg& m) {
  Value value = RefinedValue(m);
  Map& root = std::get<Map>(value.v);
  root.erase(std::remove_if(root.begin(), root.end(), [](const auto& kv) {
               return kv.first == "reason";
             }), root.end());
  for (auto& [key, child] : root) {
    if (key != "lat_ns") continue;
    Map& latency = std::get<Map>(child.v);
    latency.erase(std::remove_if(latency.begin(), latency.end(),
                                 [](const auto& kv) { return kv.first == "queue"; }),
                  latency.end());
  }
  return value;
}

Value PercentilesValue(const LatencyPercentilesNs& p) {
  return Value{Map{{"p50", Int(p.p50_ns)},
                   {"p90", Int(p.p90_ns)},
                   {"p99", Int(p.p99_ns)},
                   {"max", Int(p.max_ns)}}};
}

Value CountersValue(const std::map<std::string, std::uint64_t>& counters) {
  Map map;
  for (const auto& [name, count] : counters) map.emplace_back(name, Uint(count));
  return Value{map};
}

Value StatsValue(const StatsMsg& m) {
  return Value{Map{{"v", Uint(1)},
                   {"t_ns", Int(m.t_ns)},
                   {"window_ns", Int(m.window_ns)},
                   {"received", Uint(m.received)},
                   {"published", Uint(m.published)},
                   {"rejected", CountersValue(m.rejected)},
                   {"dropped", CountersValue(m.dropped)},
                   {"streams", CountersValue(m.streams)},
                   {"socket", CountersValue(m.socket)},
                   {"lat_ns", Value{Map{{"decode", PercentilesValue(m.latency.decode)},
                                        {"queue", PercentilesValue(m.latency.queue)},
                                        {"field", PercentilesValue(m.latency.field)},
                                        {"net", PercentilesValue(m.latency.network)},
                                        {"fit", PercentilesValue(m.latency.fit)},
                                        {"total", PercentilesValue(m.latency.total)}}}}}};
}

Value ObjectValue(const ObjectMsg& m) {
  Array vertices;
  for (Eigen::Index i = 0; i < m.mesh.vertices.size(); ++i) {
    vertices.push_back(F32(m.mesh.vertices.data()[i]));
  }
  Array faces;
  for (Eigen::Index i = 0; i < m.mesh.faces.size(); ++i)
    faces.push_back(Int(m.mesh.faces.data()[i]));
  return Value{
      Map{{"v", Uint(1)}, {"id", Str(m.id)}, {"verts", Value{vertices}}, {"faces", Value{faces}}}};
}

// ---------------------------------------------------------------------------------------------
// Seeded random messages.

class RandomMessages {
 public:
  explicit RandomMessages(std::uint64_t seed) : rng_(seed) {}

  std::mt19937_64& rng() { return rng_; }

  // Integers of every msgpack width: a random number shifted right by a random amount.
  std::uint64_t Uint64() { return rng_() >> (rng_() % 64); }
  std::int64_t Int64() {
    const auto magnitude = static_cast<std::int64_t>(Uint64() >> 1);
    return rng_() % 2 == 0 ? magnitude : -magnitude - 1;
  }
  std::int64_t NonNegativeInt64() { return static_cast<std::int64_t>(Uint64() >> 1); }

  // Mostly ordinary values, sometimes ones whose bits are easy to lose (-0, subnormal, a full
  // 53-bit mantissa at the top of the field's range; past the range a value is out_of_range).
  double Double(double scale) {
    switch (rng_() % 16) {
      case 0:
        return -0.0;
      case 1:
        return std::numeric_limits<double>::denorm_min() * static_cast<double>(rng_() % 1000);
      case 2:
        return (rng_() % 2 == 0 ? 1 : -1) * std::nextafter(kMaxBeta, 0.0) / 3;
      default:
        return std::uniform_real_distribution<double>(-scale, scale)(rng_);
    }
  }

  std::string Id() {
    static constexpr std::string_view kAlphabet =
        "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_/.:";
    std::string id(1 + rng_() % 32, ' ');
    for (char& c : id) c = kAlphabet[rng_() % kAlphabet.size()];
    return id;
  }

  HandParams Hand() {
    HandParams hand;
    for (double& x : hand.pose) x = Double(3.0);
    for (double& x : hand.betas) x = Double(2.0);
    for (double& x : hand.trans) x = Double(1.0);
    hand.side = rng_() % 2 == 0 ? Side::kRight : Side::kLeft;
    return hand;
  }

  FrameMsg Frame() {
    FrameMsg m;
    m.stream = Id();
    m.seq = Uint64();
    m.t_ns = Int64();
    m.hand = Hand();
    m.object.id = Id();
    std::normal_distribution<double> normal;
    double norm = 0.0;
    do {
      for (double& q : m.object.q_wxyz) q = normal(rng_);
      norm = std::sqrt(
          m.object.q_wxyz[0] * m.object.q_wxyz[0] + m.object.q_wxyz[1] * m.object.q_wxyz[1] +
          m.object.q_wxyz[2] * m.object.q_wxyz[2] + m.object.q_wxyz[3] * m.object.q_wxyz[3]);
    } while (norm < 1e-3);
    for (double& q : m.object.q_wxyz) q /= norm;
    for (double& t : m.object.t) t = Double(2.0);
    return m;
  }

  RefinedMsg Refined() {
    RefinedMsg m;
    m.stream = Id();
    m.seq = Uint64();
    m.t_ns = Int64();
    m.hand = Hand();
    m.contact.num_points = static_cast<std::uint32_t>(Uint64());
    m.contact.in_contact = rng_() % 2 == 0;
    for (bool& finger : m.contact.fingers) finger = rng_() % 2 == 0;
    m.status = static_cast<RefineStatus>(rng_() % 3);
    if (m.status != RefineStatus::kRefined) m.reason = Id();
    m.latency = {NonNegativeInt64(), NonNegativeInt64(), NonNegativeInt64(), NonNegativeInt64(),
                 NonNegativeInt64(), NonNegativeInt64()};
    return m;
  }

  LatencyPercentilesNs Percentiles() {
    std::array<std::int64_t, 4> values = {NonNegativeInt64(), NonNegativeInt64(),
                                          NonNegativeInt64(), NonNegativeInt64()};
    std::sort(values.begin(), values.end());
    return {values[0], values[1], values[2], values[3]};
  }

  StatsMsg Stats() {
    StatsMsg m;
    m.t_ns = Int64();
    m.window_ns = 1 + NonNegativeInt64() / 2;
    m.received = Uint64();
    m.published = Uint64();
    for (int i = 0; i < kNumDecodeReasons; ++i) {
      if (rng_() % 2 == 0) m.rejected[std::string(DecodeReasonName(DecodeReason(i)))] = Uint64();
    }
    if (rng_() % 2 == 0) m.rejected["multipart"] = Uint64();
    if (rng_() % 2 == 0) m.dropped["superseded"] = Uint64();
    m.streams["active"] = Uint64();
    if (rng_() % 2 == 0) m.socket["malformed"] = Uint64();
    m.latency = {Percentiles(), Percentiles(), Percentiles(), Percentiles(), Percentiles(),
                 Percentiles()};
    return m;
  }

  ReadyMsg Ready() {
    ReadyMsg m;
    m.t_ns = Int64();
    m.instance = Uint64();
    m.workers = static_cast<std::uint32_t>(rng_() % 64 + 1);
    m.queue_policy = rng_() % 2 == 0 ? "latest" : "all";
    m.shard_count = static_cast<std::uint32_t>(rng_() % 8 + 1);
    m.shard_index = static_cast<std::uint32_t>(rng_() % m.shard_count);
    return m;
  }

  ObjectMsg Object() {
    ObjectMsg m;
    m.id = Id();
    const int num_vertices = 3 + static_cast<int>(rng_() % 50);
    const int num_faces = 1 + static_cast<int>(rng_() % 60);
    m.mesh.vertices.resize(num_vertices, 3);
    std::uniform_real_distribution<float> coordinate(-0.5f, 0.5f);
    for (Eigen::Index i = 0; i < m.mesh.vertices.size(); ++i) {
      m.mesh.vertices.data()[i] = coordinate(rng_);
    }
    m.mesh.faces.resize(num_faces, 3);
    for (Eigen::Index i = 0; i < m.mesh.faces.size(); ++i) {
      m.mesh.faces.data()[i] = static_cast<int>(rng_() % num_vertices);
    }
    return m;
  }

 private:
  std::mt19937_64 rng_;
};

// ---------------------------------------------------------------------------------------------
// Exact comparisons: bit patterns, so that -0.0 and 0.0 differ.

template <typename T, std::size_t N>
::testing::AssertionResult SameBits(const std::array<T, N>& a, const std::array<T, N>& b) {
  if (std::memcmp(a.data(), b.data(), sizeof(T) * N) == 0) return ::testing::AssertionSuccess();
  for (std::size_t i = 0; i < N; ++i) {
    if (std::memcmp(&a[i], &b[i], sizeof(T)) != 0) {
      return ::testing::AssertionFailure() << "element " << i << ": " << a[i] << " vs " << b[i];
    }
  }
  return ::testing::AssertionFailure();
}

void ExpectSameHand(const HandParams& a, const HandParams& b) {
  EXPECT_EQ(a.side, b.side);
  EXPECT_TRUE(SameBits(a.pose, b.pose));
  EXPECT_TRUE(SameBits(a.betas, b.betas));
  EXPECT_TRUE(SameBits(a.trans, b.trans));
}

void ExpectSamePercentiles(const LatencyPercentilesNs& a, const LatencyPercentilesNs& b) {
  EXPECT_EQ(a.p50_ns, b.p50_ns);
  EXPECT_EQ(a.p90_ns, b.p90_ns);
  EXPECT_EQ(a.p99_ns, b.p99_ns);
  EXPECT_EQ(a.max_ns, b.max_ns);
}

void ExpectSameFrame(const FrameMsg& a, const FrameMsg& b) {
  EXPECT_EQ(a.stream, b.stream);
  EXPECT_EQ(a.seq, b.seq);
  EXPECT_EQ(a.t_ns, b.t_ns);
  ExpectSameHand(a.hand, b.hand);
  EXPECT_EQ(a.object.id, b.object.id);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(a.object.q_wxyz[i], b.object.q_wxyz[i], kQuaternionRoundTripTolerance);
  }
  EXPECT_TRUE(SameBits(a.object.t, b.object.t));
}

void ExpectSameRefined(const RefinedMsg& a, const RefinedMsg& b) {
  EXPECT_EQ(a.stream, b.stream);
  EXPECT_EQ(a.seq, b.seq);
  EXPECT_EQ(a.t_ns, b.t_ns);
  ExpectSameHand(a.hand, b.hand);
  EXPECT_EQ(a.contact.num_points, b.contact.num_points);
  EXPECT_EQ(a.contact.in_contact, b.contact.in_contact);
  EXPECT_EQ(a.contact.fingers, b.contact.fingers);
  EXPECT_EQ(a.status, b.status);
  EXPECT_EQ(a.reason, b.reason);
  EXPECT_EQ(a.latency.decode_ns, b.latency.decode_ns);
  EXPECT_EQ(a.latency.queue_ns, b.latency.queue_ns);
  EXPECT_EQ(a.latency.field_ns, b.latency.field_ns);
  EXPECT_EQ(a.latency.network_ns, b.latency.network_ns);
  EXPECT_EQ(a.latency.fit_ns, b.latency.fit_ns);
  EXPECT_EQ(a.latency.total_ns, b.latency.total_ns);
}

void ExpectSameStats(const StatsMsg& a, const StatsMsg& b) {
  EXPECT_EQ(a.t_ns, b.t_ns);
  EXPECT_EQ(a.window_ns, b.window_ns);
  EXPECT_EQ(a.received, b.received);
  EXPECT_EQ(a.published, b.published);
  EXPECT_EQ(a.rejected, b.rejected);
  EXPECT_EQ(a.dropped, b.dropped);
  EXPECT_EQ(a.streams, b.streams);
  EXPECT_EQ(a.socket, b.socket);
  ExpectSamePercentiles(a.latency.decode, b.latency.decode);
  ExpectSamePercentiles(a.latency.queue, b.latency.queue);
  ExpectSamePercentiles(a.latency.field, b.latency.field);
  ExpectSamePercentiles(a.latency.network, b.latency.network);
  ExpectSamePercentiles(a.latency.fit, b.latency.fit);
  ExpectSamePercentiles(a.latency.total, b.latency.total);
}

void ExpectSameObject(const ObjectMsg& a, const ObjectMsg& b) {
  EXPECT_EQ(a.id, b.id);
  ASSERT_EQ(a.mesh.vertices.rows(), b.mesh.vertices.rows());
  ASSERT_EQ(a.mesh.faces.rows(), b.mesh.faces.rows());
  EXPECT_EQ(a.mesh.vertices, b.mesh.vertices);
  EXPECT_EQ(a.mesh.faces, b.mesh.faces);
}

// ---------------------------------------------------------------------------------------------
// Round trips.

TEST(CodecRoundTrip, FrameThroughEncodeAndThroughTheDocumentedLayout) {
  RandomMessages random(kSeed);
  for (int trial = 0; trial < kNumRoundTripTrials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const FrameMsg m = random.Frame();
    ASSERT_FALSE(Validate(m).has_value()) << Validate(m)->message;
    const DecodeResult<FrameMsg> encoded = DecodeFrame(Encode(m));
    ASSERT_TRUE(encoded.ok()) << encoded.error().message;
    ExpectSameFrame(encoded.value(), m);
    const DecodeResult<FrameMsg> documented = DecodeFrame(Pack(FrameValue(m)));
    ASSERT_TRUE(documented.ok()) << documented.error().message;
    ExpectSameFrame(documented.value(), m);
  }
}

TEST(CodecRoundTrip, Refined) {
  RandomMessages random(kSeed + 1);
  for (int trial = 0; trial < kNumRoundTripTrials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const RefinedMsg m = random.Refined();
    const DecodeResult<RefinedMsg> encoded = DecodeRefined(Encode(m));
    ASSERT_TRUE(encoded.ok()) << encoded.error().message;
    ExpectSameRefined(encoded.value(), m);
    const DecodeResult<RefinedMsg> documented = DecodeRefined(Pack(RefinedValue(m)));
    ASSERT_TRUE(documented.ok()) << documented.error().message;
    ExpectSameRefined(documented.value(), m);
  }
}

TEST(CodecRoundTrip, ARefinedMessageOfRevision12DecodesWithoutTheKeysOf13) {
  RandomMessages random(kSeed + 5);
  RefinedMsg m = random.Refined();
  const DecodeResult<RefinedMsg> old = DecodeRefined(Pack(RefinedValue12(m)));
  ASSERT_TRUE(old.ok()) << old.error().message;
  EXPECT_TRUE(old.value().reason.empty());
  EXPECT_EQ(old.value().latency.queue_ns, 0);
  m.reason.clear();
  m.latency.queue_ns = 0;
  ExpectSameRefined(old.value(), m);
}

TEST(CodecRoundTrip, Ready) {
  RandomMessages random(kSeed + 6);
  for (int trial = 0; trial < kNumRoundTripTrials; ++trial) {
    const ReadyMsg m = random.Ready();
    const DecodeResult<ReadyMsg> decoded = DecodeReady(Encode(m));
    ASSERT_TRUE(decoded.ok()) << decoded.error().message;
    EXPECT_EQ(decoded.value().t_ns, m.t_ns);
    EXPECT_EQ(decoded.value().instance, m.instance);
    EXPECT_EQ(decoded.value().workers, m.workers);
    EXPECT_EQ(decoded.value().queue_policy, m.queue_policy);
    EXPECT_EQ(decoded.value().shard_index, m.shard_index);
    EXPECT_EQ(decoded.value().shard_count, m.shard_count);
  }
  ReadyMsg bad = random.Ready();
  bad.shard_index = bad.shard_count;
  ASSERT_TRUE(Validate(bad).has_value());
  EXPECT_EQ(Validate(bad)->reason, DecodeReason::kOutOfRange);
  const DecodeResult<ReadyMsg> rejected = DecodeReady(Encode(bad));
  ASSERT_FALSE(rejected.ok());
  EXPECT_EQ(rejected.error().reason, DecodeReason::kOutOfRange);
}

TEST(CodecRoundTrip, Stats) {
  RandomMessages random(kSeed + 2);
  for (int trial = 0; trial < kNumRoundTripTrials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const StatsMsg m = random.Stats();
    const DecodeResult<StatsMsg> encoded = DecodeStats(Encode(m));
    ASSERT_TRUE(encoded.ok()) << encoded.error().message;
    ExpectSameStats(encoded.value(), m);
    const DecodeResult<StatsMsg> documented = DecodeStats(Pack(StatsValue(m)));
    ASSERT_TRUE(documented.ok()) << documented.error().message;
    ExpectSameStats(documented.value(), m);
  }
}

TEST(CodecRoundTrip, Object) {
  RandomMessages random(kSeed + 3);
  for (int trial = 0; trial < kNumRoundTripTrials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const ObjectMsg m = random.Object();
    const DecodeResult<ObjectMsg> encoded = DecodeObject(Encode(m));
    ASSERT_TRUE(encoded.ok()) << encoded.error().message;
    ExpectSameObject(encoded.value(), m);
    const DecodeResult<ObjectMsg> documented = DecodeObject(Pack(ObjectValue(m)));
    ASSERT_TRUE(documented.ok()) << documented.error().message;
    ExpectSameObject(documented.value(), m);
  }
}

TEST(CodecRoundTrip, NearUnitQuaternionIsNormalised) {
  FrameMsg m = RandomMessages(kSeed).Frame();
  m.object.q_wxyz = {1.0 + 0.5 * kQuaternionNormTolerance, 0.0, 0.0, 0.0};
  const DecodeResult<FrameMsg> decoded = DecodeFrame(Encode(m));
  ASSERT_TRUE(decoded.ok()) << decoded.error().message;
  EXPECT_EQ(decoded.value().object.q_wxyz, (std::array<double, 4>{1.0, 0.0, 0.0, 0.0}));
}

TEST(CodecRoundTrip, IntegersStandForFloatsAndUnknownKeysAreIgnored) {
  const FrameMsg m = RandomMessages(kSeed).Frame();
  Value value = FrameValue(m);
  At(value, "hand.trans") = Value{Array{Int(0), Uint(1), Int(-2)}};
  std::get<Map>(value.v).emplace_back("future_key", Value{Map{{"x", Nil()}}});
  const DecodeResult<FrameMsg> decoded = DecodeFrame(Pack(value));
  ASSERT_TRUE(decoded.ok()) << decoded.error().message;
  EXPECT_EQ(decoded.value().hand.trans, (std::array<double, 3>{0.0, 1.0, -2.0}));
}

TEST(CodecRoundTrip, ReasonNamesAreDistinctSnakeCase) {
  std::set<std::string_view> names;
  for (int i = 0; i < kNumDecodeReasons; ++i) {
    const std::string_view name = DecodeReasonName(DecodeReason(i));
    EXPECT_TRUE(std::all_of(name.begin(), name.end(), [](char c) {
      return (c >= 'a' && c <= 'z') || c == '_';
    })) << name;
    names.insert(name);
  }
  EXPECT_EQ(names.size(), static_cast<std::size_t>(kNumDecodeReasons));
}

// ---------------------------------------------------------------------------------------------
// Each rule of the decoder, with the reason and the field it names.

struct RejectionCase {
  std::string name;
  std::function<std::string()> payload;
  std::function<std::optional<DecodeError>(const std::string&)> decode;
  DecodeReason reason;
  std::string field;
};

template <typename Decoder>
std::function<std::optional<DecodeError>(const std::string&)> ErrorOf(Decoder decoder) {
  return [decoder](const std::string& bytes) -> std::optional<DecodeError> {
    auto result = decoder(bytes);
    if (result.ok()) return std::nullopt;
    return result.error();
  };
}

// A valid frame, refined, stats or object message, changed by `edit`.
std::function<std::string()> EditedFrame(std::function<void(Value&)> edit) {
  return [edit] {
    Value value = FrameValue(RandomMessages(kSeed).Frame());
    edit(value);
    return Pack(value);
  };
}
std::function<std::string()> EditedRefined(std::function<void(Value&)> edit) {
  return [edit] {
    Value value = RefinedValue(RandomMessages(kSeed).Refined());
    edit(value);
    return Pack(value);
  };
}
std::function<std::string()> EditedStats(std::function<void(Value&)> edit) {
  return [edit] {
    Value value = StatsValue(RandomMessages(kSeed).Stats());
    edit(value);
    return Pack(value);
  };
}
std::function<std::string()> EditedObject(std::function<void(Value&)> edit) {
  return [edit] {
    Value value = ObjectValue(RandomMessages(kSeed).Object());
    edit(value);
    return Pack(value);
  };
}

std::function<void(Value&)> Set(std::string path, Value replacement) {
  return [path, replacement](Value& root) { At(root, path) = replacement; };
}
std::function<void(Value&)> SetElement(std::string path, std::size_t index, Value replacement) {
  return [path, index, replacement](Value& root) {
    std::get<Array>(At(root, path).v).at(index) = replacement;
  };
}
std::function<void(Value&)> Remove(std::string path) {
  return [path](Value& root) { Erase(root, path); };
}

// Revision 1.1 edits of a frame's hand and object.
std::function<void(Value&)> SetHandKey(std::string key, Value value) {
  return [key, value](Value& root) {
    Map& hand = std::get<Map>(At(root, "hand").v);
    hand.erase(
        std::remove_if(hand.begin(), hand.end(), [&](const auto& kv) { return kv.first == key; }),
        hand.end());
    hand.emplace_back(key, value);
  };
}

// Replaces the hand's pose by `k` PCA coefficients and a global orientation.
std::function<void(Value&)> WithPca(std::size_t k) {
  return [k](Value& root) {
    Array pca;
    for (std::size_t i = 0; i < k; ++i) pca.push_back(F64(0.1 * static_cast<double>(i)));
    Erase(root, "hand.pose");
    SetHandKey("pca", Value{pca})(root);
    SetHandKey("global_orient", Doubles(std::array<double, 3>{0.1, 0.2, 0.3}))(root);
  };
}

Value RotmatsValue(const std::array<double, kNumRotationValues>& rotmats) {
  Array rows;
  for (int k = 0; k < kNumJoints; ++k) {
    Array row;
    for (int i = 0; i < 9; ++i) row.push_back(F64(rotmats[9 * k + i]));
    rows.push_back(Value{row});
  }
  return Value{rows};
}

std::array<double, kNumRotationValues> IdentityRotmats() {
  std::array<double, kNumRotationValues> rotmats{};
  for (int k = 0; k < kNumJoints; ++k) {
    for (int i = 0; i < 3; ++i) rotmats[9 * k + 4 * i] = 1.0;
  }
  return rotmats;
}

// Replaces the hand's pose by rotation matrices.
std::function<void(Value&)> WithRotmats(const std::array<double, kNumRotationValues>& rotmats) {
  return [rotmats](Value& root) {
    Erase(root, "hand.pose");
    SetHandKey("rotmats", RotmatsValue(rotmats))(root);
  };
}

// A rigid 4x4 transform, row-major, with a rotation about (1, 2, 3) by 0.7 rad.
std::array<double, 16> RigidMatrix() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.1, -0.2, 0.65);
  std::array<double, 16> out{};
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) out[4 * i + j] = T.matrix()(i, j);
  }
  return out;
}

std::array<double, 16> ScaledMatrix(double scale) {
  std::array<double, 16> T = RigidMatrix();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) T[4 * i + j] *= scale;
  }
  return T;
}

std::array<double, 16> ColumnMajor(const std::array<double, 16>& T) {
  std::array<double, 16> out{};
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) out[4 * j + i] = T[4 * i + j];
  }
  return out;
}

// Replaces the object's pose by `T`.
std::function<void(Value&)> WithMatrix(const std::array<double, 16>& T) {
  return [T](Value& root) {
    Map& object = std::get<Map>(At(root, "obj").v);
    object.erase(std::remove_if(object.begin(), object.end(),
                                [](const auto& kv) { return kv.first != "id"; }),
                 object.end());
    object.emplace_back("T", Doubles(T));
  };
}

std::vector<RejectionCase> RejectionCases() {
  const auto frame = ErrorOf([](const std::string& bytes) { return DecodeFrame(bytes); });
  const auto refined = ErrorOf(DecodeRefined);
  const auto stats = ErrorOf(DecodeStats);
  const auto object = ErrorOf(DecodeObject);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::string valid_frame = Encode(RandomMessages(kSeed).Frame());
  Map many_reasons;
  for (std::size_t i = 0; i <= kMaxRejectReasons; ++i) {
    many_reasons.emplace_back("reason_" + std::to_string(i), Uint(1));
  }
  Value deep = Nil();
  for (std::size_t i = 0; i < 2 * kMaxNestingDepth; ++i) deep = Value{Array{deep}};

  using R = DecodeReason;
  return {
      {"empty payload", [] { return std::string(); }, frame, R::kMalformed, ""},
      {"not msgpack", [] { return std::string("\xc1", 1); }, frame, R::kMalformed, ""},
      {"truncated", [=] { return valid_frame.substr(0, valid_frame.size() / 2); }, frame,
       R::kMalformed, ""},
      {"trailing bytes", [=] { return valid_frame + '\x00'; }, frame, R::kMalformed, ""},
      {"deep nesting", EditedFrame([=](Value& v) { std::get<Map>(v.v).emplace_back("x", deep); }),
       frame, R::kMalformed, ""},
      {"huge claimed array", [] { return std::string("\xdd\xff\xff\xff\xff", 5); }, frame,
       R::kOversize, ""},
      {"huge claimed string", [] { return std::string("\xdb\xff\xff\xff\xff", 5); }, frame,
       R::kMalformed, ""},
      {"root not a map", [] { return Pack(Value{Array{Uint(1)}}); }, frame, R::kWrongType, ""},
      {"integer map key", [] { return std::string("\x81\x01\x01", 3); }, frame, R::kWrongType, ""},
      {"missing version", EditedFrame(Remove("v")), frame, R::kMissingKey, "v"},
      {"version 2", EditedFrame(Set("v", Uint(2))), frame, R::kBadVersion, "v"},
      {"version -1", EditedFrame(Set("v", Int(-1))), frame, R::kBadVersion, "v"},
      {"version as string", EditedFrame(Set("v", Str("1"))), frame, R::kWrongType, "v"},
      {"duplicate key",
       EditedFrame([](Value& v) { std::get<Map>(v.v).emplace_back("seq", Uint(3)); }), frame,
       R::kDuplicateKey, "seq"},
      {"missing stream", EditedFrame(Remove("stream")), frame, R::kMissingKey, "stream"},
      {"stream not a string", EditedFrame(Set("stream", Int(5))), frame, R::kWrongType, "stream"},
      {"empty stream", EditedFrame(Set("stream", Str(""))), frame, R::kEmptyId, "stream"},
      {"oversize stream", EditedFrame(Set("stream", Str(std::string(kMaxIdBytes + 1, 's')))), frame,
       R::kOversize, "stream"},
      {"negative seq", EditedFrame(Set("seq", Int(-1))), frame, R::kOutOfRange, "seq"},
      {"float seq", EditedFrame(Set("seq", F64(1.5))), frame, R::kWrongType, "seq"},
      {"t_ns past int64", EditedFrame(Set("t_ns", Uint(std::uint64_t{1} << 63))), frame,
       R::kOutOfRange, "t_ns"},
      {"missing hand", EditedFrame(Remove("hand")), frame, R::kMissingKey, "hand"},
      {"hand not a map", EditedFrame(Set("hand", Value{Array{}})), frame, R::kWrongType, "hand"},
      {"bad side", EditedFrame(Set("hand.side", Str("up"))), frame, R::kBadEnum, "hand.side"},
      {"side not a string", EditedFrame(Set("hand.side", Bool(true))), frame, R::kWrongType,
       "hand.side"},
      {"missing pose", EditedFrame(Remove("hand.pose")), frame, R::kMissingKey, "hand.pose"},
      {"short pose",
       EditedFrame([](Value& v) { std::get<Array>(At(v, "hand.pose").v).pop_back(); }), frame,
       R::kWrongLength, "hand.pose"},
      {"long betas",
       EditedFrame([](Value& v) { std::get<Array>(At(v, "hand.betas").v).push_back(F64(0)); }),
       frame, R::kWrongLength, "hand.betas"},
      {"trans not an array", EditedFrame(Set("hand.trans", Str("x"))), frame, R::kWrongType,
       "hand.trans"},
      {"pose element a string", EditedFrame(SetElement("hand.pose", 3, Str("a"))), frame,
       R::kWrongType, "hand.pose[3]"},
      {"NaN pose", EditedFrame(SetElement("hand.pose", 7, F64(nan))), frame, R::kNonFinite,
       "hand.pose[7]"},
      {"infinite beta", EditedFrame(SetElement("hand.betas", 0, F64(inf))), frame, R::kNonFinite,
       "hand.betas[0]"},
      {"NaN trans as float32", EditedFrame(SetElement("hand.trans", 2, F32(std::nanf("")))), frame,
       R::kNonFinite, "hand.trans[2]"},
      {"object not a map", EditedFrame(Set("obj", Str("mug"))), frame, R::kWrongType, "obj"},
      {"missing object id", EditedFrame(Remove("obj.id")), frame, R::kMissingKey, "obj.id"},
      {"empty object id", EditedFrame(Set("obj.id", Str(""))), frame, R::kEmptyId, "obj.id"},
      {"short quaternion",
       EditedFrame([](Value& v) { std::get<Array>(At(v, "obj.q_wxyz").v).pop_back(); }), frame,
       R::kWrongLength, "obj.q_wxyz"},
      {"long quaternion",
       EditedFrame(Set("obj.q_wxyz", Value{Array{F64(1.0 + 2 * kQuaternionNormTolerance), F64(0),
                                                 F64(0), F64(0)}})),
       frame, R::kBadQuaternion, "obj.q_wxyz"},
      {"zero quaternion", EditedFrame(Set("obj.q_wxyz", Doubles(std::array<double, 4>{}))), frame,
       R::kBadQuaternion, "obj.q_wxyz"},
      {"infinite translation", EditedFrame(SetElement("obj.t", 1, F64(-inf))), frame, R::kNonFinite,
       "obj.t[1]"},
      // Finite but absurd: a hand or an object a world away, a unit error, a runaway angle.
      {"hand 1e20 m away", EditedFrame(SetElement("hand.trans", 0, F64(1e20))), frame,
       R::kOutOfRange, "hand.trans[0]"},
      {"hand in millimetres far out", EditedFrame(SetElement("hand.trans", 1, F64(-2e4))), frame,
       R::kOutOfRange, "hand.trans[1]"},
      {"object 1e38 m away", EditedFrame(SetElement("obj.t", 2, F64(1e38))), frame, R::kOutOfRange,
       "obj.t[2]"},
      {"runaway pose angle", EditedFrame(SetElement("hand.pose", 5, F64(1e6))), frame,
       R::kOutOfRange, "hand.pose[5]"},
      {"absurd shape", EditedFrame(SetElement("hand.betas", 3, F64(-1e9))), frame, R::kOutOfRange,
       "hand.betas[3]"},
      // Revision 1.1: the hand's forms and flags, the object as a matrix.
      {"bad pose space", EditedFrame(SetHandKey("pose_space", Str("average"))), frame, R::kBadEnum,
       "hand.pose_space"},
      {"bad trans origin", EditedFrame(SetHandKey("trans_origin", Str("centre"))), frame,
       R::kBadEnum, "hand.trans_origin"},
      {"mean pose space on the default hand", EditedFrame(SetHandKey("pose_space", Str("mean"))),
       frame, R::kUnsupported, "hand.pose_space"},
      {"pca on the default hand", EditedFrame(WithPca(3)), frame, R::kUnsupported, "hand.pca"},
      {"no pca coefficients", EditedFrame(WithPca(0)), frame, R::kWrongLength, "hand.pca"},
      {"too many pca coefficients", EditedFrame(WithPca(kMaxPcaCoefficients + 1)), frame,
       R::kWrongLength, "hand.pca"},
      {"pca without global_orient", EditedFrame([](Value& v) {
         WithPca(3)(v);
         Erase(v, "hand.global_orient");
       }),
       frame, R::kMissingKey, "hand.global_orient"},
      {"NaN pca", EditedFrame([nan](Value& v) {
         WithPca(3)(v);
         std::get<Array>(At(v, "hand.pca").v)[1] = F64(nan);
       }),
       frame, R::kNonFinite, "hand.pca[1]"},
      {"rotmats of 15 joints", EditedFrame([](Value& v) {
         WithRotmats(IdentityRotmats())(v);
         std::get<Array>(At(v, "hand.rotmats").v).pop_back();
       }),
       frame, R::kWrongLength, "hand.rotmats"},
      {"a rotation of 8 values", EditedFrame([](Value& v) {
         WithRotmats(IdentityRotmats())(v);
         std::get<Array>(std::get<Array>(At(v, "hand.rotmats").v)[4].v).pop_back();
       }),
       frame, R::kWrongLength, "hand.rotmats[4]"},
      {"a scaled rotation", EditedFrame([](Value& v) {
         std::array<double, kNumRotationValues> rotmats = IdentityRotmats();
         for (int i = 0; i < 9; ++i) rotmats[9 * 2 + i] *= 1.01;
         WithRotmats(rotmats)(v);
       }),
       frame, R::kBadRotation, "hand.rotmats[2]"},
      {"a reflection", EditedFrame([](Value& v) {
         std::array<double, kNumRotationValues> rotmats = IdentityRotmats();
         rotmats[9 * 15 + 8] = -1.0;
         WithRotmats(rotmats)(v);
       }),
       frame, R::kBadRotation, "hand.rotmats[15]"},
      {"mean pose space with rotmats", EditedFrame([](Value& v) {
         WithRotmats(IdentityRotmats())(v);
         SetHandKey("pose_space", Str("mean"))(v);
       }),
       frame, R::kBadEnum, "hand.pose_space"},
      {"T of 12 values", EditedFrame([](Value& v) {
         std::get<Map>(At(v, "obj").v).emplace_back("T", Doubles(std::array<double, 12>{}));
       }),
       frame, R::kWrongLength, "obj.T"},
      {"scaled T", EditedFrame(WithMatrix(ScaledMatrix(1.1))), frame, R::kNotRigid, "obj.T"},
      {"column-major T", EditedFrame(WithMatrix(ColumnMajor(RigidMatrix()))), frame, R::kNotRigid,
       "obj.T"},
      {"mirroring T", EditedFrame(WithMatrix(ScaledMatrix(-1.0))), frame, R::kNotRigid, "obj.T"},
      {"infinite T", EditedFrame([inf](Value& v) {
         std::array<double, 16> T = RigidMatrix();
         T[3] = inf;
         WithMatrix(T)(v);
       }),
       frame, R::kNonFinite, "obj.T[3]"},
      {"bad status", EditedRefined(Set("status", Str("done"))), refined, R::kBadEnum, "status"},
      {"missing status", EditedRefined(Remove("status")), refined, R::kMissingKey, "status"},
      {"negative latency", EditedRefined(Set("lat_ns.fit", Int(-1))), refined, R::kOutOfRange,
       "lat_ns.fit"},
      {"missing latency", EditedRefined(Remove("lat_ns.total")), refined, R::kMissingKey,
       "lat_ns.total"},
      {"four fingers",
       EditedRefined([](Value& v) { std::get<Array>(At(v, "contact.fingers").v).pop_back(); }),
       refined, R::kWrongLength, "contact.fingers"},
      {"finger not a bool", EditedRefined(SetElement("contact.fingers", 4, Int(1))), refined,
       R::kWrongType, "contact.fingers[4]"},
      {"contact flag an integer", EditedRefined(Set("contact.any", Int(1))), refined, R::kWrongType,
       "contact.any"},
      {"contact count past uint32", EditedRefined(Set("contact.n", Uint(std::uint64_t{1} << 32))),
       refined, R::kOutOfRange, "contact.n"},
      {"zero window", EditedStats(Set("window_ns", Int(0))), stats, R::kOutOfRange, "window_ns"},
      {"unordered percentiles", EditedStats([](Value& v) {
         At(v, "lat_ns.total.p50") = Int(10);
         At(v, "lat_ns.total.p90") = Int(9);
       }),
       stats, R::kOutOfRange, "lat_ns.total.p90"},
      {"negative percentile", EditedStats(Set("lat_ns.net.p50", Int(-5))), stats, R::kOutOfRange,
       "lat_ns.net.p50"},
      {"too many reasons", EditedStats(Set("rejected", Value{many_reasons})), stats, R::kOversize,
       "rejected"},
      {"empty reason", EditedStats(Set("rejected", Value{Map{{"", Uint(1)}}})), stats, R::kEmptyId,
       "rejected."},
      {"negative count", EditedStats(Set("rejected", Value{Map{{"malformed", Int(-1)}}})), stats,
       R::kOutOfRange, "rejected.malformed"},
      {"vertices not triples",
       EditedObject([](Value& v) { std::get<Array>(At(v, "verts").v).push_back(F32(0)); }), object,
       R::kWrongLength, "verts"},
      {"no faces", EditedObject(Set("faces", Value{Array{}})), object, R::kWrongLength, "faces"},
      {"face index past the vertices", EditedObject([](Value& v) {
         const auto num_vertices = std::get<Array>(At(v, "verts").v).size() / 3;
         std::get<Array>(At(v, "faces").v).at(2) = Int(static_cast<std::int64_t>(num_vertices));
       }),
       object, R::kOutOfRange, "faces[2]"},
      {"negative face index", EditedObject(SetElement("faces", 0, Int(-1))), object, R::kOutOfRange,
       "faces[0]"},
      {"vertex past float32", EditedObject(SetElement("verts", 2, F64(1e39))), object,
       R::kOutOfRange, "verts[2]"},
      {"NaN vertex", EditedObject(SetElement("verts", 1, F32(std::nanf("")))), object,
       R::kNonFinite, "verts[1]"},
      {"too many vertices", EditedObject([](Value& v) {
         const std::size_t num_coordinates = 3 * kMaxObjectVertices + 3;
         std::string zeros("\xdd");
         PutBigEndian(zeros, num_coordinates, 4);
         for (std::size_t i = 0; i < num_coordinates; ++i) zeros.append("\xca\0\0\0\0", 5);
         At(v, "verts") = Value{Raw{std::move(zeros)}};
       }),
       object, R::kOversize, "verts"},
  };
}

TEST(CodecRejects, EachRuleWithItsReasonAndField) {
  for (const RejectionCase& c : RejectionCases()) {
    SCOPED_TRACE(c.name);
    const std::optional<DecodeError> error = c.decode(c.payload());
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(DecodeReasonName(error->reason), DecodeReasonName(c.reason)) << error->message;
    EXPECT_EQ(error->field, c.field) << error->message;
    EXPECT_NE(error->message.find(DecodeReasonName(c.reason)), std::string::npos) << error->message;
    if (!c.field.empty()) {
      EXPECT_NE(error->message.find(c.field), std::string::npos) << error->message;
    }
  }
}

TEST(CodecRejects, DecodingAnInvalidMessageGivesItsValidationError) {
  RandomMessages random(kSeed);
  FrameMsg frame = random.Frame();
  frame.hand.pose[5] = std::numeric_limits<double>::quiet_NaN();
  RefinedMsg refined = random.Refined();
  refined.latency.total_ns = -3;
  StatsMsg stats = random.Stats();
  stats.latency.fit.max_ns = stats.latency.fit.p99_ns - 1;
  ObjectMsg object = random.Object();
  object.mesh.faces(0, 2) = static_cast<int>(object.mesh.vertices.rows());

  const auto expect_same = [](const std::optional<DecodeError>& validated, const auto& decoded) {
    ASSERT_TRUE(validated.has_value());
    ASSERT_FALSE(decoded.ok());
    EXPECT_EQ(decoded.error().reason, validated->reason);
    EXPECT_EQ(decoded.error().field, validated->field);
  };
  expect_same(Validate(frame), DecodeFrame(Encode(frame)));
  expect_same(Validate(refined), DecodeRefined(Encode(refined)));
  expect_same(Validate(stats), DecodeStats(Encode(stats)));
  expect_same(Validate(object), DecodeObject(Encode(object)));

  ObjectMsg huge = random.Object();
  huge.mesh.faces = Faces::Zero(kMaxObjectFaces + 1, 3);
  const std::optional<DecodeError> error = Validate(huge);
  ASSERT_TRUE(error.has_value());
  EXPECT_EQ(error->reason, DecodeReason::kOversize);
  EXPECT_EQ(error->field, "faces");
}

// ---------------------------------------------------------------------------------------------
// Revision 1.1: every MANO form of the hand, and the object as a matrix or absent.

constexpr int kNumFormTrials = 50;
constexpr double kFormTolerance = 1e-9;

// The default hand with a MANO-like `hands_mean` and a full, invertible PCA basis (random, as
// the test's own data: never MANO's).
const HandModel& ManoLikeModel() {
  static const HandModel model = [] {
    HandModelData data = HandModel::Default().data();
    std::mt19937_64 rng(kSeed);
    std::normal_distribution<double> normal(0.0, 0.2);
    data.hands_mean.resize(kNumArticulation);
    for (Eigen::Index i = 0; i < data.hands_mean.size(); ++i) data.hands_mean[i] = normal(rng);
    data.hands_components.resize(kNumArticulation, kNumArticulation);
    for (Eigen::Index i = 0; i < data.hands_components.size(); ++i) {
      data.hands_components.data()[i] = normal(rng);
    }
    return HandModel(data, "mano-like test model");
  }();
  return model;
}

// A hand with moderate angles (below pi, where axis-angle is unique).
HandParams ModerateHand(std::mt19937_64& rng, Side side) {
  std::uniform_real_distribution<double> angle(-0.5, 0.5);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  HandParams hand;
  for (double& x : hand.pose) x = angle(rng);
  for (double& x : hand.betas) x = unit(rng);
  for (double& x : hand.trans) x = 0.3 * unit(rng);
  hand.side = side;
  return hand;
}

std::array<double, kNumRotationValues> RotmatsOf(const HandParams& hand) {
  std::array<double, kNumRotationValues> rotmats{};
  for (int k = 0; k < kNumJoints; ++k) {
    const Eigen::Vector3d v(hand.pose[3 * k], hand.pose[3 * k + 1], hand.pose[3 * k + 2]);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(v.norm(), v.normalized()).toRotationMatrix();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) rotmats[9 * k + 3 * i + j] = R(i, j);
    }
  }
  return rotmats;
}

// The articulation of `hand` in `space`, as MANO's own code would have it for the same hand:
// minus the mean (mirrored for a left hand) in the mean space.
Eigen::VectorXd ArticulationIn(const HandParams& hand, PoseSpace space, const HandModel& model) {
  Eigen::VectorXd a = Eigen::Map<const Eigen::VectorXd>(hand.pose.data() + 3, kNumArticulation);
  if (space == PoseSpace::kMean) {
    for (int i = 0; i < kNumArticulation; ++i) {
      const double sign = hand.side == Side::kLeft && i % 3 != 0 ? -1.0 : 1.0;
      a[i] -= sign * model.data().hands_mean[i];
    }
  }
  return a;
}

FrameMsg DecodedWith(const Value& value, const HandModel& model) {
  const DecodeResult<FrameMsg> decoded = DecodeFrame(Pack(value), model);
  EXPECT_TRUE(decoded.ok()) << decoded.error().message;
  return decoded.ok() ? decoded.value() : FrameMsg{};
}

void ExpectSameHand(const HandParams& actual, const HandParams& expected, const HandModel& model,
                    const std::string& form) {
  SCOPED_TRACE(form);
  EXPECT_EQ(actual.side, expected.side);
  for (int i = 0; i < kNumPose; ++i) EXPECT_NEAR(actual.pose[i], expected.pose[i], kFormTolerance);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(actual.trans[i], expected.trans[i], kFormTolerance);
  EXPECT_EQ(actual.betas, expected.betas);
  const Points3f a = model.Pose(actual).vertices, b = model.Pose(expected).vertices;
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-6f);
}

TEST(CodecHandForms, RotmatsPcaAndPoseInBothSpacesGiveTheSameHand) {
  const HandModel& model = ManoLikeModel();
  std::mt19937_64 rng(kSeed);
  RandomMessages random(kSeed);
  for (int trial = 0; trial < kNumFormTrials; ++trial) {
    FrameMsg frame = random.Frame();
    frame.hand = ModerateHand(rng, trial % 2 == 0 ? Side::kRight : Side::kLeft);
    const HandParams& hand = frame.hand;
    const Value flat = FrameValue(frame);
    ExpectSameHand(DecodedWith(flat, model).hand, hand, model, "pose, flat (v1.0)");

    for (const PoseSpace space : {PoseSpace::kFlat, PoseSpace::kMean}) {
      const std::string space_name = space == PoseSpace::kFlat ? "flat" : "mean";
      const Eigen::VectorXd articulation = ArticulationIn(hand, space, model);
      Value pose = flat;
      Array values{F64(hand.pose[0]), F64(hand.pose[1]), F64(hand.pose[2])};
      for (int i = 0; i < kNumArticulation; ++i) values.push_back(F64(articulation[i]));
      At(pose, "hand.pose") = Value{values};
      SetHandKey("pose_space", Str(space_name))(pose);
      ExpectSameHand(DecodedWith(pose, model).hand, hand, model, "pose, " + space_name);

      // PCA: articulation = pca · components, solved for the coefficients. For a left hand, the
      // mirrored components.
      Eigen::MatrixXd components = model.data().hands_components;
      if (hand.side == Side::kLeft) {
        for (int i = 0; i < kNumArticulation; ++i) {
          if (i % 3 != 0) components.col(i) *= -1.0;
        }
      }
      const Eigen::VectorXd pca = components.transpose().fullPivLu().solve(articulation);
      Value coefficients = flat;
      WithPca(kMaxPcaCoefficients)(coefficients);
      for (int i = 0; i < kNumArticulation; ++i) {
        std::get<Array>(At(coefficients, "hand.pca").v)[static_cast<std::size_t>(i)] = F64(pca[i]);
      }
      At(coefficients, "hand.global_orient") =
          Doubles(std::array<double, 3>{hand.pose[0], hand.pose[1], hand.pose[2]});
      SetHandKey("pose_space", Str(space_name))(coefficients);
      ExpectSameHand(DecodedWith(coefficients, model).hand, hand, model, "pca, " + space_name);
    }

    Value rotmats = flat;
    WithRotmats(RotmatsOf(hand))(rotmats);
    ExpectSameHand(DecodedWith(rotmats, model).hand, hand, model, "rotmats");

    // Precedence: rotmats over pca over pose.
    Value all = rotmats;
    std::get<Map>(At(all, "hand").v).emplace_back("pose", Doubles(std::array<double, 48>{}));
    SetHandKey("pca", Value{Array{F64(1.0)}})(all);
    SetHandKey("global_orient", Doubles(std::array<double, 3>{}))(all);
    ExpectSameHand(DecodedWith(all, model).hand, hand, model, "rotmats first");
  }
}

TEST(CodecHandForms, FewerPcaCoefficientsUseTheLeadingComponents) {
  const HandModel& model = ManoLikeModel();
  RandomMessages random(kSeed);
  Value value = FrameValue(random.Frame());
  WithPca(6)(value);
  const FrameMsg decoded = DecodedWith(value, model);
  for (int i = 0; i < kNumArticulation; ++i) {
    double expected = 0.0;
    for (int c = 0; c < 6; ++c) {
      const double sign = decoded.hand.side == Side::kLeft && i % 3 != 0 ? -1.0 : 1.0;
      expected += 0.1 * c * sign * model.data().hands_components(c, i);
    }
    EXPECT_NEAR(decoded.hand.pose[3 + i], expected, kFormTolerance);
  }
  EXPECT_NEAR(decoded.hand.pose[1], 0.2, kFormTolerance);
}

TEST(CodecHandForms, WristCentredTransPutsTheWristAtTrans) {
  const HandModel& model = ManoLikeModel();
  std::mt19937_64 rng(kSeed);
  RandomMessages random(kSeed);
  for (int trial = 0; trial < kNumFormTrials; ++trial) {
    FrameMsg frame = random.Frame();
    frame.hand = ModerateHand(rng, trial % 2 == 0 ? Side::kRight : Side::kLeft);
    Value value = FrameValue(frame);
    SetHandKey("trans_origin", Str("wrist"))(value);
    const FrameMsg decoded = DecodedWith(value, model);
    // Posed with MANO's trans, the wrist lands on the wrist-centred trans that was sent.
    const PosedHand posed = model.Pose(decoded.hand);
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(posed.keypoints(0, a), frame.hand.trans[a], kFormTolerance) << "trial " << trial;
    }
    // And it differs from MANO's convention by J0(betas).
    SetHandKey("trans_origin", Str("mano"))(value);
    const FrameMsg mano = DecodedWith(value, model);
    EXPECT_EQ(mano.hand.trans, frame.hand.trans);
  }
}

TEST(CodecObjectForms, MatrixAndQuaternionGiveTheSamePose) {
  RandomMessages random(kSeed);
  for (int trial = 0; trial < kNumFormTrials; ++trial) {
    const FrameMsg frame = random.Frame();
    const Eigen::Quaterniond q(frame.object.q_wxyz[0], frame.object.q_wxyz[1],
                               frame.object.q_wxyz[2], frame.object.q_wxyz[3]);
    const Eigen::Matrix3d R = q.toRotationMatrix();
    std::array<double, 16> T{};
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) T[4 * i + j] = R(i, j);
      T[4 * i + 3] = frame.object.t[i];
    }
    T[15] = 1.0;
    Value value = FrameValue(frame);
    WithMatrix(T)(value);
    const DecodeResult<FrameMsg> by_matrix = DecodeFrame(Pack(value));
    const DecodeResult<FrameMsg> by_quaternion = DecodeFrame(Encode(frame));
    ASSERT_TRUE(by_matrix.ok()) << by_matrix.error().message;
    ASSERT_TRUE(by_quaternion.ok());
    const auto& a = by_matrix.value().object;
    const auto& b = by_quaternion.value().object;
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.t, b.t);
    const Eigen::Quaterniond qa(a.q_wxyz[0], a.q_wxyz[1], a.q_wxyz[2], a.q_wxyz[3]);
    const Eigen::Quaterniond qb(b.q_wxyz[0], b.q_wxyz[1], b.q_wxyz[2], b.q_wxyz[3]);
    EXPECT_NEAR(std::abs(qa.dot(qb)), 1.0, 1e-12) << "trial " << trial;
    EXPECT_NEAR(std::sqrt(qa.squaredNorm()), 1.0, 1e-15);
    // Within the tolerance, a slightly off matrix is projected onto a rotation.
    for (int i = 0; i < 3; ++i) T[4 * i + i] *= 1.0 + 0.5 * kRotationTolerance;
    WithMatrix(T)(value);
    EXPECT_TRUE(DecodeFrame(Pack(value)).ok());
  }
}

TEST(CodecObjectForms, AFrameWithoutAnObjectRoundTrips) {
  RandomMessages random(kSeed);
  FrameMsg frame = random.Frame();
  frame.object = ObjectPose{};
  frame.object.id.clear();
  ASSERT_FALSE(frame.has_object());
  EXPECT_FALSE(Validate(frame).has_value());
  const std::string bytes = Encode(frame);
  const DecodeResult<FrameMsg> decoded = DecodeFrame(bytes);
  ASSERT_TRUE(decoded.ok()) << decoded.error().message;
  EXPECT_FALSE(decoded.value().has_object());
  EXPECT_EQ(decoded.value().hand.pose, frame.hand.pose);
  Value documented = FrameValue(frame);
  Erase(documented, "obj");
  const DecodeResult<FrameMsg> from_layout = DecodeFrame(Pack(documented));
  ASSERT_TRUE(from_layout.ok()) << from_layout.error().message;
  EXPECT_FALSE(from_layout.value().has_object());
  EXPECT_EQ(Encode(from_layout.value()), bytes);
}

// ---------------------------------------------------------------------------------------------
// Revision 1.2: hands given as keypoints or vertices, and the refined hand's points.

constexpr int kNumObservedTrials = 200;

// A frame whose hand is `kind`, with random points, confidences (the palm always seen) and
// flags; a shape only when `shape_given`.
FrameMsg ObservedFrame(RandomMessages& random, HandObservation::Kind kind) {
  std::mt19937_64& rng = random.rng();
  FrameMsg m = random.Frame();
  m.hand.pose = {};
  m.hand.trans = {};
  HandObservation seen;
  seen.kind = kind;
  seen.order = rng() % 2 == 0 ? KeypointOrder::kMano : KeypointOrder::kMediapipe;
  seen.shape_given = rng() % 2 == 0;
  if (!seen.shape_given) m.hand.betas = {};
  std::uniform_real_distribution<double> position(-1.0, 1.0), unit(0.0, 1.0);
  if (kind == HandObservation::Kind::kKeypoints) {
    for (int k = 0; k < kNumKeypoints; ++k) {
      for (int c = 0; c < 3; ++c) seen.keypoints(k, c) = position(rng);
      seen.confidence[k] = rng() % 4 == 0 ? 0.0 : unit(rng);
    }
    for (int k : kPalmKeypoints) seen.confidence[k] = 0.5 + 0.5 * unit(rng);
  } else {
    seen.vertices.resize(HandModel::Default().num_vertices(), 3);
    for (Eigen::Index i = 0; i < seen.vertices.size(); ++i) {
      seen.vertices.data()[i] = static_cast<float>(position(rng));
    }
  }
  m.return_vertices = rng() % 2 == 0;
  m.observation = seen;
  return m;
}

void ExpectSameObservation(const FrameMsg& a, const FrameMsg& b) {
  ExpectSameHand(a.hand, b.hand);
  EXPECT_EQ(a.return_vertices, b.return_vertices);
  ASSERT_EQ(a.observation.has_value(), b.observation.has_value());
  if (!a.observation) return;
  const HandObservation &x = *a.observation, &y = *b.observation;
  EXPECT_EQ(x.kind, y.kind);
  EXPECT_EQ(x.shape_given, y.shape_given);
  if (x.kind == HandObservation::Kind::kVertices) {
    EXPECT_EQ(x.vertices, y.vertices);
    return;
  }
  EXPECT_EQ(x.order, y.order);
  EXPECT_EQ(x.keypoints, y.keypoints);
  EXPECT_TRUE(SameBits(x.confidence, y.confidence));
}

TEST(CodecObservedHands, KeypointAndVertexFramesRoundTrip) {
  RandomMessages random(kSeed + 4);
  for (int trial = 0; trial < kNumObservedTrials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const FrameMsg m = ObservedFrame(random, trial % 2 == 0 ? HandObservation::Kind::kKeypoints
                                                            : HandObservation::Kind::kVertices);
    ASSERT_FALSE(Validate(m).has_value()) << Validate(m)->message;
    const DecodeResult<FrameMsg> decoded = DecodeFrame(Encode(m));
    ASSERT_TRUE(decoded.ok()) << decoded.error().message;
    ExpectSameFrame(decoded.value(), m);
    ExpectSameObservation(decoded.value(), m);
  }
}

// The keypoints of a frame, as rows of a msgpack array.
Value KeypointRows(const Keypoints& rows) {
  Array out;
  for (int k = 0; k < kNumKeypoints; ++k) {
    out.push_back(Value{Array{F64(rows(k, 0)), F64(rows(k, 1)), F64(rows(k, 2))}});
  }
  return Value{out};
}

// Replaces the hand's parameters by the keypoints of `mano` (MANO's order) listed in `order`,
// with `confidence` (MANO's order) listed likewise.
std::function<void(Value&)> WithKeypoints(const Keypoints& mano, KeypointOrder order,
                                          const KeypointValues& confidence) {
  return [=](Value& root) {
    for (const char* key : {"hand.pose", "hand.betas", "hand.trans"}) Erase(root, key);
    SetHandKey("keypoints", KeypointRows(FromManoOrder(mano, order)))(root);
    SetHandKey("keypoint_order", Str(std::string(KeypointOrderName(order))))(root);
    Array listed;
    for (int i = 0; i < kNumKeypoints; ++i) {
      const int k = order == KeypointOrder::kMano ? i : kManoOfMediapipe[i];
      listed.push_back(F64(confidence[k]));
    }
    SetHandKey("confidence", Value{listed})(root);
  };
}

std::function<void(Value&)> WithKeypoints() {
  Keypoints rows;
  for (int k = 0; k < kNumKeypoints; ++k) rows.row(k) = Eigen::RowVector3d(0.01 * k, 0.02, 0.5);
  KeypointValues ones;
  ones.fill(1.0);
  return WithKeypoints(rows, KeypointOrder::kMano, ones);
}

// Replaces the hand's parameters by `n` vertices.
std::function<void(Value&)> WithVertices(int n) {
  return [n](Value& root) {
    for (const char* key : {"hand.pose", "hand.betas", "hand.trans"}) Erase(root, key);
    Array rows;
    for (int v = 0; v < n; ++v) rows.push_back(Value{Array{F32(0.1f), F32(0.2f), F32(0.3f)}});
    SetHandKey("vertices", Value{rows})(root);
  };
}

std::function<void(Value&)> Then(std::function<void(Value&)> first,
                                 std::function<void(Value&)> second) {
  return [first, second](Value& root) {
    first(root);
    second(root);
  };
}

// Sets element `c` of row `row` of the hand's array `key`.
std::function<void(Value&)> SetPoint(std::string key, std::size_t row, std::size_t c, Value x) {
  return [key, row, c, x](Value& root) {
    Value& rows = At(root, "hand." + key);
    std::get<Array>(std::get<Array>(rows.v).at(row).v).at(c) = x;
  };
}

TEST(CodecObservedHands, EachNewRuleWithItsReasonAndField) {
  const auto frame = ErrorOf([](const std::string& bytes) { return DecodeFrame(bytes); });
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const int num_vertices = HandModel::Default().num_vertices();
  using R = DecodeReason;
  const std::vector<RejectionCase> cases = {
      {"20 keypoints",
       EditedFrame(Then(WithKeypoints(),
                        [](Value& v) { std::get<Array>(At(v, "hand.keypoints").v).pop_back(); })),
       frame, R::kWrongLength, "hand.keypoints"},
      {"a keypoint of 2 values",
       EditedFrame(
           Then(WithKeypoints(),
                [](Value& v) {
                  std::get<Array>(std::get<Array>(At(v, "hand.keypoints").v).at(3).v).pop_back();
                })),
       frame, R::kWrongLength, "hand.keypoints[3]"},
      {"keypoints not rows",
       EditedFrame(Then(WithKeypoints(),
                        SetHandKey("keypoints", Doubles(std::array<double, kNumKeypoints>{})))),
       frame, R::kWrongType, "hand.keypoints[0]"},
      {"20 confidences",
       EditedFrame(Then(WithKeypoints(),
                        [](Value& v) { std::get<Array>(At(v, "hand.confidence").v).pop_back(); })),
       frame, R::kWrongLength, "hand.confidence"},
      {"unknown keypoint order",
       EditedFrame(Then(WithKeypoints(), SetHandKey("keypoint_order", Str("openpose")))), frame,
       R::kBadEnum, "hand.keypoint_order"},
      {"confidence above 1",
       EditedFrame(Then(WithKeypoints(), SetElement("hand.confidence", 4, F64(1.5)))), frame,
       R::kOutOfRange, "hand.confidence[4]"},
      {"negative confidence",
       EditedFrame(Then(WithKeypoints(), SetElement("hand.confidence", 9, F64(-0.1)))), frame,
       R::kOutOfRange, "hand.confidence[9]"},
      {"NaN confidence",
       EditedFrame(Then(WithKeypoints(), SetElement("hand.confidence", 2, F64(nan)))), frame,
       R::kNonFinite, "hand.confidence[2]"},
      {"too few keypoints seen",
       EditedFrame(Then(WithKeypoints(),
                        SetHandKey("confidence", Doubles(std::array<double, kNumKeypoints>{})))),
       frame, R::kOutOfRange, "hand.confidence"},
      {"NaN keypoint", EditedFrame(Then(WithKeypoints(), SetPoint("keypoints", 5, 1, F64(nan)))),
       frame, R::kNonFinite, "hand.keypoints[5][1]"},
      {"keypoint in millimetres",
       EditedFrame(Then(WithKeypoints(), SetPoint("keypoints", 7, 2, F64(2e4)))), frame,
       R::kOutOfRange, "hand.keypoints[7][2]"},
      {"keypoint as a string",
       EditedFrame(Then(WithKeypoints(), SetPoint("keypoints", 1, 0, Str("0")))), frame,
       R::kWrongType, "hand.keypoints[1][0]"},
      {"vertex count of another model", EditedFrame(WithVertices(num_vertices - 1)), frame,
       R::kWrongLength, "hand.vertices"},
      {"NaN vertex",
       EditedFrame(Then(WithVertices(num_vertices), SetPoint("vertices", 10, 0, F64(nan)))), frame,
       R::kNonFinite, "hand.vertices[10][0]"},
      {"return_vertices not a bool",
       EditedFrame(Then(WithKeypoints(), SetHandKey("return_vertices", Int(1)))), frame,
       R::kWrongType, "hand.return_vertices"},
      {"neither parameters nor points", EditedFrame(Remove("hand.pose")), frame, R::kMissingKey,
       "hand.pose"},
  };
  for (const RejectionCase& c : cases) {
    SCOPED_TRACE(c.name);
    const std::optional<DecodeError> error = c.decode(c.payload());
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(DecodeReasonName(error->reason), DecodeReasonName(c.reason)) << error->message;
    EXPECT_EQ(error->field, c.field) << error->message;
    EXPECT_NE(error->message.find(c.field), std::string::npos) << error->message;
  }
  // The count a vertex frame needs is in the message.
  const std::optional<DecodeError> error = frame(EditedFrame(WithVertices(num_vertices + 5))());
  ASSERT_TRUE(error.has_value());
  EXPECT_NE(error->message.find(std::to_string(num_vertices)), std::string::npos) << error->message;
}

TEST(CodecObservedHands, MediapipeOrderGivesTheSameKeypointsInManoOrder) {
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<double> position(-0.2, 0.2), unit(0.1, 1.0);
  Keypoints mano;
  KeypointValues confidence;
  for (int k = 0; k < kNumKeypoints; ++k) {
    for (int c = 0; c < 3; ++c) mano(k, c) = position(rng);
    confidence[k] = unit(rng);
  }
  const auto decoded = [&](KeypointOrder order) {
    Value value = FrameValue(RandomMessages(kSeed).Frame());
    WithKeypoints(mano, order, confidence)(value);
    DecodeResult<FrameMsg> result = DecodeFrame(Pack(value));
    EXPECT_TRUE(result.ok()) << result.error().message;
    return std::move(result).value();
  };
  const FrameMsg from_mano = decoded(KeypointOrder::kMano);
  const FrameMsg from_mediapipe = decoded(KeypointOrder::kMediapipe);
  ASSERT_TRUE(from_mano.observation && from_mediapipe.observation);
  EXPECT_EQ(from_mano.observation->keypoints, mano);
  EXPECT_EQ(from_mediapipe.observation->keypoints, mano);
  EXPECT_EQ(from_mediapipe.observation->confidence, confidence);
  EXPECT_EQ(from_mediapipe.observation->order, KeypointOrder::kMediapipe);
  EXPECT_FALSE(from_mediapipe.observation->shape_given);
  // MediaPipe's landmark 4 is the thumb tip, MANO's keypoint 16; landmark 1 the thumb's base.
  const Keypoints listed = FromManoOrder(mano, KeypointOrder::kMediapipe);
  EXPECT_EQ(listed.row(4), mano.row(16));
  EXPECT_EQ(listed.row(1), mano.row(13));
  EXPECT_EQ(listed.row(8), mano.row(17));
  EXPECT_EQ(listed.row(20), mano.row(20));
}

TEST(CodecObservedHands, ParametersComeFirstAndPointsNeedNoShape) {
  // A hand with both a pose and keypoints is read from its pose (the forms' priority).
  Value both = FrameValue(RandomMessages(kSeed).Frame());
  SetHandKey("keypoints", KeypointRows(Keypoints::Zero()))(both);
  SetHandKey("return_vertices", Bool(true))(both);
  const DecodeResult<FrameMsg> parameters = DecodeFrame(Pack(both));
  ASSERT_TRUE(parameters.ok()) << parameters.error().message;
  EXPECT_FALSE(parameters.value().observation.has_value());
  // A hand of parameters may ask for its vertices too, and the flag survives a round trip.
  EXPECT_TRUE(parameters.value().return_vertices);
  const DecodeResult<FrameMsg> again = DecodeFrame(Encode(parameters.value()));
  ASSERT_TRUE(again.ok()) << again.error().message;
  EXPECT_TRUE(again.value().return_vertices);
  ExpectSameFrame(again.value(), parameters.value());
  // Points with a shape and an (unused) translation: the shape is held.
  Value shaped = FrameValue(RandomMessages(kSeed).Frame());
  const std::array<double, kNumBetas> betas = {0.5, -0.25, 0, 0, 0, 0, 0, 0, 0, 1};
  WithVertices(HandModel::Default().num_vertices())(shaped);
  SetHandKey("betas", Doubles(betas))(shaped);
  SetHandKey("trans", Doubles(std::array<double, 3>{1, 2, 3}))(shaped);
  SetHandKey("return_vertices", Bool(true))(shaped);
  const DecodeResult<FrameMsg> vertices = DecodeFrame(Pack(shaped));
  ASSERT_TRUE(vertices.ok()) << vertices.error().message;
  ASSERT_TRUE(vertices.value().observation.has_value());
  EXPECT_EQ(vertices.value().observation->kind, HandObservation::Kind::kVertices);
  EXPECT_TRUE(vertices.value().observation->shape_given);
  EXPECT_EQ(vertices.value().hand.betas, betas);
  EXPECT_EQ(vertices.value().hand.trans, (std::array<double, 3>{}));
  EXPECT_TRUE(vertices.value().return_vertices);
}

TEST(CodecObservedHands, RefinedKeypointsAndVerticesRoundTripInTheFramesOrder) {
  RandomMessages random(kSeed + 5);
  std::uniform_real_distribution<double> position(-1.0, 1.0);
  for (int trial = 0; trial < kNumObservedTrials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    RefinedMsg m = random.Refined();
    Keypoints keypoints;
    for (int i = 0; i < keypoints.size(); ++i) keypoints.data()[i] = position(random.rng());
    m.keypoints = keypoints;
    m.keypoint_order = trial % 2 == 0 ? KeypointOrder::kMano : KeypointOrder::kMediapipe;
    if (trial % 3 == 0) m.vertices = Points3f::Random(1 + trial, 3);
    ASSERT_FALSE(Validate(m).has_value()) << Validate(m)->message;
    const DecodeResult<RefinedMsg> decoded = DecodeRefined(Encode(m));
    ASSERT_TRUE(decoded.ok()) << decoded.error().message;
    ExpectSameRefined(decoded.value(), m);
    ASSERT_TRUE(decoded.value().keypoints.has_value());
    EXPECT_EQ(*decoded.value().keypoints, keypoints);
    EXPECT_EQ(decoded.value().keypoint_order, m.keypoint_order);
    ASSERT_EQ(decoded.value().vertices.has_value(), m.vertices.has_value());
    if (m.vertices) {
      EXPECT_EQ(*decoded.value().vertices, *m.vertices);
    }
  }
  // A refined hand's keypoints are checked like a frame's.
  RefinedMsg bad = random.Refined();
  bad.keypoints = Keypoints::Zero();
  (*bad.keypoints)(16, 0) = std::numeric_limits<double>::infinity();
  bad.keypoint_order = KeypointOrder::kMediapipe;
  const DecodeResult<RefinedMsg> decoded = DecodeRefined(Encode(bad));
  ASSERT_FALSE(decoded.ok());
  EXPECT_EQ(decoded.error().reason, DecodeReason::kNonFinite);
  EXPECT_EQ(decoded.error().field, "hand.keypoints[4][0]");  // MediaPipe's thumb tip.
}

// ---------------------------------------------------------------------------------------------
// Fuzzing: whatever the bytes, a decoder returns a valid message or an error, and never throws.

// Decodes `bytes` with every decoder and checks the contract; returns how many accepted them.
int DecodeWithEveryDecoder(const std::string& bytes) {
  int accepted = 0;
  const auto check = [&](const auto& result) {
    if (result.ok()) {
      ++accepted;
      const std::optional<DecodeError> error = Validate(result.value());
      EXPECT_FALSE(error.has_value()) << error->message;
    } else {
      EXPECT_FALSE(result.error().message.empty());
      EXPECT_LT(static_cast<int>(result.error().reason), kNumDecodeReasons);
    }
  };
  EXPECT_NO_THROW({
    check(DecodeFrame(bytes));
    check(DecodeRefined(bytes));
    check(DecodeStats(bytes));
    check(DecodeObject(bytes));
  });
  return accepted;
}

TEST(CodecFuzz, RandomBytes) {
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kNumRandomByteTrials; ++trial) {
    std::string bytes(rng() % (kMaxRandomBytes + 1), '\0');
    for (char& byte : bytes) byte = static_cast<char>(rng() & 0xff);
    // Half the trials start like a map, so that decoding gets past the first byte.
    if (!bytes.empty() && trial % 2 == 0) bytes[0] = static_cast<char>(0x80 | (rng() % 16));
    DecodeWithEveryDecoder(bytes);
    if (HasFailure()) FAIL() << "trial " << trial;
  }
}

TEST(CodecFuzz, MutatedValidPayloads) {
  RandomMessages random(kSeed);
  std::mt19937_64& rng = random.rng();
  int num_accepted = 0;
  for (int trial = 0; trial < kNumMutationTrials; ++trial) {
    std::string bytes;
    switch (trial % 6) {
      case 0:
        bytes = Encode(random.Frame());
        break;
      case 4:
        bytes = Encode(ObservedFrame(random, HandObservation::Kind::kKeypoints));
        break;
      case 5:
        bytes = Encode(ObservedFrame(random, HandObservation::Kind::kVertices));
        break;
      case 1:
        bytes = Encode(random.Refined());
        break;
      case 2:
        bytes = Encode(random.Stats());
        break;
      default:
        bytes = Encode(random.Object());
        break;
    }
    const int num_mutations = 1 + static_cast<int>(rng() % kMaxMutationsPerTrial);
    for (int i = 0; i < num_mutations && !bytes.empty(); ++i) {
      const std::size_t at = rng() % bytes.size();
      switch (rng() % 4) {
        case 0:
          bytes[at] = static_cast<char>(bytes[at] ^ (1 << (rng() % 8)));
          break;
        case 1:
          bytes[at] = static_cast<char>(rng() & 0xff);
          break;
        case 2:
          bytes.resize(at);
          break;
        default:
          bytes.insert(at, 1, static_cast<char>(rng() & 0xff));
          break;
      }
    }
    num_accepted += DecodeWithEveryDecoder(bytes);
    if (HasFailure()) FAIL() << "trial " << trial;
  }
  // Flips in float mantissas leave valid messages, so both outcomes must have been exercised.
  EXPECT_GT(num_accepted, 0);
  EXPECT_LT(num_accepted, kNumMutationTrials);
}

// ---------------------------------------------------------------------------------------------
// Hand parameters.

TEST(HandParams, MirroredTwiceIsExactlyTheIdentity) {
  RandomMessages random(kSeed);
  for (int trial = 0; trial < kNumRoundTripTrials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const HandParams hand = random.Hand();
    const HandParams mirrored = Mirrored(hand);
    EXPECT_NE(mirrored.side, hand.side);
    for (int j = 0; j < kNumJoints; ++j) {
      EXPECT_EQ(mirrored.pose[3 * j], hand.pose[3 * j]);
      EXPECT_EQ(mirrored.pose[3 * j + 1], -hand.pose[3 * j + 1]);
      EXPECT_EQ(mirrored.pose[3 * j + 2], -hand.pose[3 * j + 2]);
    }
    EXPECT_EQ(mirrored.trans[0], -hand.trans[0]);
    EXPECT_EQ(mirrored.trans[1], hand.trans[1]);
    EXPECT_EQ(mirrored.trans[2], hand.trans[2]);
    EXPECT_TRUE(SameBits(mirrored.betas, hand.betas));
    ExpectSameHand(Mirrored(mirrored), hand);
  }
}

TEST(HandParams, SideNamesRoundTrip) {
  for (Side side : {Side::kRight, Side::kLeft}) EXPECT_EQ(ParseSide(SideName(side)), side);
  EXPECT_EQ(SideName(Side::kRight), "right");
  EXPECT_EQ(SideName(Side::kLeft), "left");
  EXPECT_FALSE(ParseSide("Right").has_value());
  EXPECT_FALSE(ParseSide("").has_value());
  for (RefineStatus status :
       {RefineStatus::kRefined, RefineStatus::kPassthrough, RefineStatus::kDegraded}) {
    EXPECT_EQ(ParseRefineStatus(RefineStatusName(status)), status);
  }
  EXPECT_FALSE(ParseRefineStatus("Refined").has_value());
}

// ---------------------------------------------------------------------------------------------
// Endpoints over real sockets.

class Endpoints : public ::testing::Test {
 protected:
  // Publishes `payload` on `topic` until `subscriber` receives a message (its subscription has
  // reached the publisher), at most `kMaxJoinAttempts` times.
  static std::optional<Received> PublishUntilReceived(Publisher& publisher, Subscriber& subscriber,
                                                      std::string_view topic,
                                                      std::string_view payload) {
    for (int attempt = 0; attempt < kMaxJoinAttempts; ++attempt) {
      publisher.Publish(topic, payload);
      if (std::optional<Received> received = subscriber.Receive(kJoinPollTimeout)) return received;
    }
    return std::nullopt;
  }

  // Streams frames once joined and checks that each arrives intact and in order.
  static void StreamFrames(Publisher& publisher, Subscriber& subscriber) {
    RandomMessages random(kSeed);
    const FrameMsg join = random.Frame();
    std::optional<Received> joined =
        PublishUntilReceived(publisher, subscriber, kFrameTopic, Encode(join));
    ASSERT_TRUE(joined.has_value()) << "no message after " << kMaxJoinAttempts << " attempts";
    // Join messages still in flight are drained before the stream starts.
    while (subscriber.Receive(std::chrono::milliseconds(50))) {
    }
    std::vector<FrameMsg> sent;
    for (int i = 0; i < kNumStreamedFrames; ++i) {
      FrameMsg frame = random.Frame();
      frame.seq = static_cast<std::uint64_t>(i);
      publisher.Publish(kFrameTopic, Encode(frame));
      sent.push_back(std::move(frame));
    }
    for (const FrameMsg& expected : sent) {
      std::optional<Received> received = subscriber.Receive(kReceiveTimeout);
      ASSERT_TRUE(received.has_value()) << "frame " << expected.seq << " did not arrive";
      EXPECT_EQ(received->topic, kFrameTopic);
      const DecodeResult<FrameMsg> decoded = DecodeFrame(received->payload);
      ASSERT_TRUE(decoded.ok()) << decoded.error().message;
      ExpectSameFrame(decoded.value(), expected);
    }
  }

  zmq::context_t context_;
};

TEST_F(Endpoints, TcpOnAPortTheSystemChooses) {
  Publisher publisher(context_, "tcp://127.0.0.1:*");
  EXPECT_EQ(publisher.endpoint().rfind("tcp://127.0.0.1:", 0), 0u) << publisher.endpoint();
  EXPECT_EQ(publisher.endpoint().find('*'), std::string::npos) << publisher.endpoint();
  Subscriber subscriber(context_, publisher.endpoint(), {std::string(kFrameTopic)});
  StreamFrames(publisher, subscriber);
  EXPECT_EQ(subscriber.counters().malformed, 0u);
}

TEST_F(Endpoints, Inproc) {
  Publisher publisher(context_, "inproc://toch-transports-test");
  EXPECT_EQ(publisher.endpoint(), "inproc://toch-transports-test");
  Subscriber subscriber(context_, publisher.endpoint(), {std::string(kFrameTopic)});
  StreamFrames(publisher, subscriber);
}

TEST_F(Endpoints, SubscriberBindsAndPublisherConnects) {
  Subscriber::Options sub_options;
  sub_options.attach = Attach::kBind;
  Subscriber subscriber(context_, "tcp://127.0.0.1:*", {std::string(kFrameTopic)}, sub_options);
  Publisher::Options pub_options;
  pub_options.attach = Attach::kConnect;
  Publisher publisher(context_, subscriber.endpoint(), pub_options);
  StreamFrames(publisher, subscriber);
}

TEST_F(Endpoints, ReceiveTimesOutWithAnEmptyResult) {
  Publisher publisher(context_, "tcp://127.0.0.1:*");
  Subscriber subscriber(context_, publisher.endpoint(), {std::string(kFrameTopic)});
  constexpr std::chrono::milliseconds kTimeout{30};
  const auto start = std::chrono::steady_clock::now();
  EXPECT_FALSE(subscriber.Receive(kTimeout).has_value());
  EXPECT_GE(std::chrono::steady_clock::now() - start, kTimeout);
  EXPECT_FALSE(subscriber.Receive(std::chrono::milliseconds(0)).has_value());
  EXPECT_THROW(static_cast<void>(subscriber.Receive(std::chrono::milliseconds(-1))),
               std::invalid_argument);
}

TEST_F(Endpoints, WrongPartCountsAndOtherTopicsAreCountedAndSkipped) {
  // A raw PUB socket, to send what `Publisher` cannot.
  zmq::socket_t raw(context_, zmq::socket_type::pub);
  raw.bind("inproc://toch-transports-raw");
  Subscriber subscriber(context_, "inproc://toch-transports-raw", {std::string(kFrameTopic)});
  const auto send = [&raw](const std::vector<std::string>& parts) {
    for (std::size_t i = 0; i < parts.size(); ++i) {
      const auto flags = i + 1 < parts.size() ? zmq::send_flags::sndmore : zmq::send_flags::none;
      ASSERT_TRUE(raw.send(zmq::buffer(parts[i]), flags).has_value());
    }
  };
  std::optional<Received> joined;
  for (int attempt = 0; attempt < kMaxJoinAttempts && !joined; ++attempt) {
    send({"frame", "join"});
    joined = subscriber.Receive(kJoinPollTimeout);
  }
  ASSERT_TRUE(joined.has_value());
  while (subscriber.Receive(std::chrono::milliseconds(50))) {
  }
  const Subscriber::Counters before = subscriber.counters();

  send({"frame"});
  send({"frame", "a", "b"});
  send({"frame", "a", "b", "c", "d"});
  send({"frames", "payload"});
  send({"frame", "last"});
  std::optional<Received> received = subscriber.Receive(kReceiveTimeout);
  ASSERT_TRUE(received.has_value());
  EXPECT_EQ(received->topic, "frame");
  EXPECT_EQ(received->payload, "last");
  EXPECT_EQ(subscriber.counters().malformed - before.malformed, 3u);
  EXPECT_EQ(subscriber.counters().other_topic - before.other_topic, 1u);
  EXPECT_EQ(subscriber.counters().received - before.received, 1u);
}

TEST_F(Endpoints, InvalidOptionsAndEndpointsThrowWithTheirReason) {
  Publisher::Options pub_options;
  pub_options.send_high_water_mark = -1;
  const Status pub_status = pub_options.Validate();
  EXPECT_FALSE(pub_status.ok());
  EXPECT_EQ(pub_status.message(),
            "Publisher::Options::send_high_water_mark = -1. Violated constraint: "
            "send_high_water_mark >= 0");
  EXPECT_THROW(Publisher(context_, "tcp://127.0.0.1:*", pub_options), std::invalid_argument);

  Subscriber::Options sub_options;
  sub_options.max_message_bytes = 0;
  const Status sub_status = sub_options.Validate();
  EXPECT_FALSE(sub_status.ok());
  EXPECT_NE(sub_status.message().find("max_message_bytes = 0"), std::string::npos)
      << sub_status.message();
  EXPECT_TRUE(Subscriber::Options().Validate().ok());
  EXPECT_THROW(Subscriber(context_, "inproc://x", {}), std::invalid_argument);

  EXPECT_THROW(Publisher(context_, "bogus://nowhere"), TransportError);
  Publisher taken(context_, "tcp://127.0.0.1:*");
  try {
    Publisher second(context_, taken.endpoint());
    ADD_FAILURE() << "binding a taken port succeeded";
  } catch (const TransportError& e) {
    EXPECT_NE(std::string(e.what()).find(taken.endpoint()), std::string::npos) << e.what();
  }
}

// Binds a publisher on `endpoint`, retrying while the port is still held by a publisher that was
// just closed (ZeroMQ closes sockets in the background).
void RebindPublisher(zmq::context_t& context, std::optional<Publisher>& publisher,
                     const std::string& endpoint) {
  for (int attempt = 0; attempt < kMaxJoinAttempts; ++attempt) {
    try {
      publisher.emplace(context, endpoint);
      return;
    } catch (const TransportError&) {
      std::this_thread::sleep_for(kJoinPollTimeout);
    }
  }
  FAIL() << "cannot bind " << endpoint << " again";
}

constexpr std::int64_t kSmallMaxMessageBytes = std::int64_t{1} << 20;

TEST_F(Endpoints, ASubscriberReconnectsAfterAMessageOverItsLimit) {
  Publisher publisher(context_, "tcp://127.0.0.1:*");
  Subscriber::Options options;
  options.max_message_bytes = kSmallMaxMessageBytes;
  Subscriber subscriber(context_, publisher.endpoint(), {std::string(kFrameTopic)}, options);
  ASSERT_TRUE(PublishUntilReceived(publisher, subscriber, kFrameTopic, "join"));
  EXPECT_EQ(subscriber.counters().disconnects, 0u);

  publisher.Publish(kFrameTopic, std::string(2 * kSmallMaxMessageBytes, 'x'));
  const std::optional<Received> after =
      PublishUntilReceived(publisher, subscriber, kFrameTopic, "after");
  ASSERT_TRUE(after.has_value()) << "the subscriber stayed deaf after the oversized message";
  EXPECT_EQ(after->payload, "after");
  EXPECT_GE(subscriber.counters().disconnects, 1u);
  EXPECT_GE(subscriber.counters().reconnects, 1u);
}

TEST_F(Endpoints, ASubscriberReconnectsToARestartedPublisherAfterAMessageOverItsLimit) {
  std::optional<Publisher> publisher(std::in_place, context_, "tcp://127.0.0.1:*");
  const std::string endpoint = publisher->endpoint();
  Subscriber::Options options;
  options.max_message_bytes = kSmallMaxMessageBytes;
  Subscriber subscriber(context_, endpoint, {std::string(kFrameTopic)}, options);
  ASSERT_TRUE(PublishUntilReceived(*publisher, subscriber, kFrameTopic, "join"));

  publisher->Publish(kFrameTopic, std::string(2 * kSmallMaxMessageBytes, 'x'));
  // The subscriber sees the oversized message before the publisher goes away.
  EXPECT_FALSE(subscriber.Receive(std::chrono::milliseconds(100)).has_value());
  publisher.reset();
  RebindPublisher(context_, publisher, endpoint);
  ASSERT_TRUE(publisher.has_value());
  const std::optional<Received> after =
      PublishUntilReceived(*publisher, subscriber, kFrameTopic, "after restart");
  ASSERT_TRUE(after.has_value()) << "the subscriber stayed deaf after the publisher restarted";
  EXPECT_EQ(after->payload, "after restart");
  EXPECT_GE(subscriber.counters().disconnects, 1u);
  EXPECT_GE(subscriber.counters().reconnects, 1u);
}

TEST_F(Endpoints, ASubscriberReceivesFromARestartedPublisherAndCountsTheDisconnect) {
  std::optional<Publisher> publisher(std::in_place, context_, "tcp://127.0.0.1:*");
  const std::string endpoint = publisher->endpoint();
  Subscriber subscriber(context_, endpoint, {std::string(kFrameTopic)});
  ASSERT_TRUE(PublishUntilReceived(*publisher, subscriber, kFrameTopic, "join"));
  publisher.reset();
  RebindPublisher(context_, publisher, endpoint);
  ASSERT_TRUE(publisher.has_value());
  const std::optional<Received> after =
      PublishUntilReceived(*publisher, subscriber, kFrameTopic, "after restart");
  ASSERT_TRUE(after.has_value());
  EXPECT_EQ(after->payload, "after restart");
  EXPECT_GE(subscriber.counters().disconnects, 1u);
}

TEST_F(Endpoints, APublisherDisconnectsASubscriptionOverItsLimit) {
  Publisher::Options options;
  options.max_message_bytes = 1024;
  Publisher publisher(context_, "tcp://127.0.0.1:*", options);
  // A subscription is the topic and one byte, so this one is over the limit.
  const std::string long_topic(2048, 't');
  Subscriber oversized(context_, publisher.endpoint(), {long_topic});
  Subscriber within(context_, publisher.endpoint(), {std::string(kFrameTopic)});
  ASSERT_TRUE(PublishUntilReceived(publisher, within, kFrameTopic, "join"));
  for (int attempt = 0; attempt < kMaxJoinAttempts && publisher.counters().disconnects == 0;
       ++attempt) {
    publisher.Publish(long_topic, "payload");
    EXPECT_FALSE(oversized.Receive(kJoinPollTimeout).has_value());
  }
  EXPECT_GE(publisher.counters().disconnects, 1u);
  EXPECT_EQ(Publisher::Options().max_message_bytes, std::int64_t{64} << 10);
  Publisher::Options invalid;
  invalid.max_message_bytes = 0;
  EXPECT_NE(invalid.Validate().message().find("Publisher::Options::max_message_bytes = 0"),
            std::string::npos);
}

TEST_F(Endpoints, ReceiveThrowsOnceTheContextIsShutDown) {
  Subscriber subscriber(context_, "inproc://toch-transports-shutdown", {""});
  context_.shutdown();
  EXPECT_THROW(static_cast<void>(subscriber.Receive(std::chrono::milliseconds(10))),
               TransportError);
}

}  // namespace
}  // namespace toch::transports
