// Tests of toch::replay: the procedural object families (and their re-tessellation), the .tochrec recording format (round
// trips, corruption, files cut at every byte), the clean sequence synthesis (determinism, phases,
// penetration, contacts, left hands) and the noise sets (statistics, the R calibration, temporal
// correlation).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/metrics.h"
#include "toch/core/raycast.h"
#include "toch/replay/dataset.h"
#include "toch/replay/noise.h"
#include "toch/replay/objects.h"
#include "toch/replay/recording.h"
#include "toch/replay/synth.h"
#include "toch/transports/codec.h"

namespace toch::replay {
namespace {

constexpr std::uint64_t kSeed = 20220823;
constexpr int kSeedsPerFamily = 3;
/// Sequences synthesised once for the synthesis and noise tests.
constexpr int kNumSequences = 12;
/// The clean stream is checked for penetration every this many frames.
constexpr int kPenetrationFrameStride = 4;
constexpr double kMaxPenetrationMm = 1.0;
/// A hand vertex within this distance of the object counts as contact (TOCH's 2 mm).
constexpr double kContactDistanceM = 0.002;
/// Relative tolerance of a measured sigma over the frames of `kNumSequences` sequences.
constexpr double kSigmaRelativeTolerance = 0.05;
/// The R calibration must hold within this relative tolerance of the paper's raw MPJPE.
constexpr double kCalibrationRelativeTolerance = 0.10;
constexpr double kMinTrackerAutocorrelation = 0.5;
constexpr double kMaxIidAutocorrelation = 0.15;
constexpr int kNumCorruptionTrials = 300;

std::filesystem::path TempPath(const std::string& name) {
  return std::filesystem::temp_directory_path() /
         ("toch_replay_test_" + std::to_string(::getpid()) + "_" + name);
}

/// The bytes of every frame, to compare streams exactly.
std::string Bytes(const std::vector<transports::FrameMsg>& frames) {
  std::string out;
  for (const auto& f : frames) out += transports::Encode(f);
  return out;
}

Eigen::Isometry3d WorldFromObject(const transports::FrameMsg& frame) {
  const auto& q = frame.object.q_wxyz;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
  T.translation() = Vec3d(frame.object.t[0], frame.object.t[1], frame.object.t[2]);
  return T;
}

/// The hand's vertices of `frame` in the object's frame.
Points3f HandInObject(const transports::FrameMsg& frame) {
  const HandModel& model = HandModel::Default();
  return model.Pose(model.Transformed(frame.hand, WorldFromObject(frame).inverse())).vertices;
}

/// The smallest distance of any hand vertex to the object's surface, metres (0 when inside).
double NearestDistance(const Points3f& hand, const RayScene& object) {
  double nearest = std::numeric_limits<double>::infinity();
  for (int v = 0; v < hand.rows(); ++v) {
    const Vec3f p = hand.row(v).transpose();
    if (object.Contains(p)) return 0.0;
    if (const auto c = object.Closest(p, 0.05f)) nearest = std::min<double>(nearest, c->distance);
  }
  return nearest;
}

// --- Objects ----------------------------------------------------------------------------------

TEST(ObjectsTest, EveryFamilyIsWatertightOutwardAndInRange) {
  for (ObjectFamily family : AllObjectFamilies()) {
    for (int s = 0; s < kSeedsPerFamily; ++s) {
      const SynthObject object = MakeObject(family, kSeed + s);
      SCOPED_TRACE(object.id);
      EXPECT_TRUE(IsClosedAndOriented(object.mesh));
      EXPECT_GT(SignedVolume(object.mesh), 0.0);
      EXPECT_GE(object.mesh.num_faces(), kMinObjectFaces);
      EXPECT_LE(object.mesh.num_faces(), kMaxObjectFaces);
      const Eigen::RowVector3f extent =
          object.mesh.vertices.colwise().maxCoeff() - object.mesh.vertices.colwise().minCoeff();
      EXPECT_GE(extent.maxCoeff(), kMinObjectExtentM);
      EXPECT_LE(extent.maxCoeff(), kMaxObjectExtentM);
      EXPECT_EQ(object.family, ObjectFamilyName(family));
    }
  }
}

TEST(ObjectsTest, RetessellatedObjectsReachTheirFaceCountClosedWithTheSameShape) {
  for (ObjectFamily family : AllObjectFamilies()) {
    const SynthObject base = MakeObject(family, kSeed);
    const double volume = SignedVolume(base.mesh);
    const Eigen::RowVector3f extent =
        base.mesh.vertices.colwise().maxCoeff() - base.mesh.vertices.colwise().minCoeff();
    for (int target : {1000, 16000, 100000}) {
      const SynthObject object = MakeObjectWithFaces(family, kSeed, target);
      SCOPED_TRACE(object.id);
      EXPECT_NEAR(object.mesh.num_faces(), target, 0.05 * target);
      EXPECT_TRUE(IsClosedAndOriented(object.mesh));
      EXPECT_EQ(object.family, base.family);
      // The same surface sampled more or less finely: the volume and the box agree to within
      // what a coarse tessellation cuts off its curves.
      EXPECT_NEAR(SignedVolume(object.mesh), volume, 0.1 * volume);
      const Eigen::RowVector3f e =
          object.mesh.vertices.colwise().maxCoeff() - object.mesh.vertices.colwise().minCoeff();
      EXPECT_LT((e - extent).cwiseAbs().maxCoeff(), 0.05f * extent.maxCoeff());
    }
  }
  EXPECT_THROW(MakeObjectWithFaces(ObjectFamily::kMug, kSeed, kMinTessellatedFaces - 1),
               std::invalid_argument);
  EXPECT_THROW(MakeObjectWithFaces(ObjectFamily::kMug, kSeed, kMaxTessellatedFaces + 1),
               std::invalid_argument);
}

TEST(ObjectsTest, SameSeedSameMeshAndNamesRoundTrip) {
  for (ObjectFamily family : AllObjectFamilies()) {
    const SynthObject a = MakeObject(family, kSeed), b = MakeObject(family, kSeed);
    EXPECT_EQ(a.mesh.vertices, b.mesh.vertices);
    EXPECT_EQ(a.mesh.faces, b.mesh.faces);
    EXPECT_EQ(ParseObjectFamily(ObjectFamilyName(family)), family);
  }
  EXPECT_FALSE(ParseObjectFamily("teapot"));
}

TEST(ObjectsTest, SplitsAreDisjointAndCoverEveryFamily) {
  std::vector<ObjectFamily> all;
  for (const char* split : {"train", "val", "test"}) {
    const auto families = DefaultFamilies(split);
    EXPECT_FALSE(families.empty()) << split;
    all.insert(all.end(), families.begin(), families.end());
  }
  std::sort(all.begin(), all.end());
  EXPECT_EQ(std::adjacent_find(all.begin(), all.end()), all.end());
  EXPECT_EQ(all.size(), static_cast<std::size_t>(kNumObjectFamilies));
}

// --- Recordings -------------------------------------------------------------------------------

Recording SmallRecording() {
  Recording r;
  r.header.fps = 30.0;
  r.header.seed = 42;
  r.header.split = "train";
  r.header.noise_set = "T0.01";
  r.header.object_id = "sphere_000";
  r.header.object_mesh = "objects/sphere_000.ply";
  r.header.object_num_vertices = 100;
  r.header.object_num_faces = 196;
  r.header.source = "replay_test";
  r.header.grasp = "power";
  r.header.phase_starts = {0, 3, 5, 7, 8};
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> normal;
  for (int i = 0; i < 10; ++i) {
    transports::FrameMsg f;
    f.stream = "train_00000";
    f.seq = static_cast<std::uint64_t>(i);
    f.t_ns = i * 33'333'333;
    for (double& p : f.hand.pose) p = 0.1 * normal(rng);
    for (double& b : f.hand.betas) b = normal(rng);
    for (double& t : f.hand.trans) t = 0.1 * normal(rng);
    f.hand.side = i % 2 ? Side::kLeft : Side::kRight;
    f.object.id = "sphere_000";
    f.object.t = {normal(rng), normal(rng), normal(rng)};
    r.clean.push_back(f);
    f.hand.trans[0] += 0.01;
    r.noisy.push_back(f);
  }
  return r;
}

TEST(RecordingTest, RoundTripIsExact) {
  const Recording r = SmallRecording();
  const auto path = TempPath("round_trip.tochrec");
  WriteRecording(path, r);
  const Recording back = ReadRecording(path);
  std::filesystem::remove(path);
  EXPECT_EQ(back.header.version, kRecordingVersion);
  EXPECT_EQ(back.header.fps, r.header.fps);
  EXPECT_EQ(back.header.seed, r.header.seed);
  EXPECT_EQ(back.header.split, r.header.split);
  EXPECT_EQ(back.header.noise_set, r.header.noise_set);
  EXPECT_EQ(back.header.object_id, r.header.object_id);
  EXPECT_EQ(back.header.object_mesh, r.header.object_mesh);
  EXPECT_EQ(back.header.object_num_vertices, r.header.object_num_vertices);
  EXPECT_EQ(back.header.object_num_faces, r.header.object_num_faces);
  EXPECT_EQ(back.header.source, r.header.source);
  EXPECT_EQ(back.header.grasp, r.header.grasp);
  EXPECT_EQ(back.header.phase_starts, r.header.phase_starts);
  EXPECT_TRUE(back.header.phase_names.empty());
  EXPECT_EQ(Bytes(back.clean), Bytes(r.clean));
  EXPECT_EQ(Bytes(back.noisy), Bytes(r.noisy));
  EXPECT_EQ(EncodeRecording(back), EncodeRecording(r));
  EXPECT_EQ(PhaseOfFrame(back.header, 0), Phase::kApproach);
  EXPECT_EQ(PhaseOfFrame(back.header, 5), Phase::kHold);
  EXPECT_EQ(PhaseOfFrame(back.header, 9), Phase::kRetreat);
}

TEST(RecordingTest, WriterAppendsFrameByFrame) {
  const Recording r = SmallRecording();
  const auto path = TempPath("append.tochrec");
  {
    RecordingWriter writer(path, r.header);
    for (std::size_t i = 0; i < r.clean.size(); ++i) writer.Append(r.clean[i], r.noisy[i]);
    EXPECT_EQ(writer.num_frames(), static_cast<std::int64_t>(r.clean.size()));
    writer.Close();
  }
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::filesystem::remove(path);
  EXPECT_EQ(bytes, EncodeRecording(r));
}

/// The message of the `RecordingError` that decoding `bytes` throws, or "" when it decodes.
std::string DecodeErrorOf(const std::string& bytes) {
  try {
    DecodeRecording(bytes, "mem.tochrec");
  } catch (const RecordingError& e) {
    return e.what();
  }
  return "";
}

TEST(RecordingTest, CorruptionNamesTheFileAndRecord) {
  const std::string good = EncodeRecording(SmallRecording());
  // A flipped byte in the payload of the third record (clean frame 0 is record 1).
  std::string flipped = good;
  flipped[good.size() / 2] = static_cast<char>(flipped[good.size() / 2] ^ 0x5A);
  const std::string flip_error = DecodeErrorOf(flipped);
  EXPECT_NE(flip_error.find("mem.tochrec: record "), std::string::npos) << flip_error;

  const std::string truncated_error = DecodeErrorOf(good.substr(0, good.size() - 7));
  EXPECT_NE(truncated_error.find("truncated"), std::string::npos) << truncated_error;
  EXPECT_NE(truncated_error.find("record 20"), std::string::npos) << truncated_error;

  EXPECT_NE(DecodeErrorOf("not a recording").find("bad magic"), std::string::npos);
  EXPECT_NE(DecodeErrorOf(good.substr(0, 8)).find("no header"), std::string::npos);

  const auto missing = TempPath("missing.tochrec");
  try {
    ReadRecording(missing);
    ADD_FAILURE() << "no error for a missing file";
  } catch (const RecordingError& e) {
    EXPECT_NE(std::string(e.what()).find(missing.string()), std::string::npos);
  }
}

TEST(RecordingTest, AFileCutAtAnyByteReadsBackEveryWholeInstantBeforeTheCut) {
  Recording r = SmallRecording();
  r.clean.resize(4);
  r.noisy.resize(4);
  const auto path = TempPath("cut.tochrec");
  {
    RecordingWriter writer(path, r.header);
    for (std::size_t i = 0; i < r.clean.size(); ++i) writer.Append(r.clean[i], r.noisy[i]);
    writer.Close();
  }
  const std::string bytes = EncodeRecording(r);
  ASSERT_EQ(std::filesystem::file_size(path), bytes.size());
  // Where each record ends: the header's, then clean 0, noisy 0, clean 1, ...
  std::vector<std::size_t> ends;
  for (std::size_t offset = 8; offset < bytes.size();) {
    std::uint32_t length = 0;  // the record's u32 length, little-endian
    for (int b = 0; b < 4; ++b) {
      const auto byte = static_cast<unsigned char>(bytes[offset + static_cast<std::size_t>(b)]);
      length |= static_cast<std::uint32_t>(byte) << (8 * b);
    }
    offset += 9 + length;
    ends.push_back(offset);
  }
  ASSERT_EQ(ends.size(), 1 + 2 * r.clean.size());
  // Cut the file itself, from its end down to nothing, as a writer killed mid-write leaves it.
  for (std::size_t cut = bytes.size(); cut-- > 0;) {
    std::filesystem::resize_file(path, cut);
    if (cut < ends[0]) {  // the header is not whole: nothing to play
      EXPECT_THROW(ReadRecordingUpToCut(path), RecordingError) << "cut at byte " << cut;
      continue;
    }
    CutRecording read;
    ASSERT_NO_THROW(read = ReadRecordingUpToCut(path)) << "cut at byte " << cut;
    const auto records = static_cast<std::size_t>(
        std::upper_bound(ends.begin(), ends.end(), cut) - ends.begin());
    const std::size_t instants = (records - 1) / 2;  // both records of each
    ASSERT_EQ(read.recording.clean.size(), instants) << "cut at byte " << cut;
    ASSERT_EQ(read.recording.noisy.size(), instants) << "cut at byte " << cut;
    EXPECT_EQ(Bytes(read.recording.clean),
              Bytes({r.clean.begin(), r.clean.begin() + static_cast<std::ptrdiff_t>(instants)}));
    EXPECT_EQ(Bytes(read.recording.noisy),
              Bytes({r.noisy.begin(), r.noisy.begin() + static_cast<std::ptrdiff_t>(instants)}));
    EXPECT_EQ(read.recording.header.phase_starts, r.header.phase_starts);
    const bool whole = std::find(ends.begin(), ends.end(), cut) != ends.end() && records % 2 == 1;
    EXPECT_EQ(read.truncated.has_value(), !whole) << "cut at byte " << cut;
    // The strict reader, which the analyses use, refuses every cut but one between instants.
    if (!whole) {
      EXPECT_THROW(ReadRecording(path), RecordingError) << "cut at byte " << cut;
    }
  }
  std::filesystem::remove(path);
}

TEST(RecordingTest, RandomCorruptionNeverCrashes) {
  const std::string good = EncodeRecording(SmallRecording());
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kNumCorruptionTrials; ++trial) {
    std::string bad = good;
    const int mutations = 1 + static_cast<int>(rng() % 4);
    for (int m = 0; m < mutations; ++m) {
      bad[rng() % bad.size()] = static_cast<char>(rng());
    }
    if (rng() % 3 == 0) bad.resize(rng() % bad.size());
    try {
      DecodeRecording(bad, "fuzz");
    } catch (const RecordingError&) {
      // Expected for most mutations; anything else would escape and fail the test.
    }
  }
}

TEST(RecordingTest, RejectsUnequalStreamsAndBadHeaders) {
  Recording r = SmallRecording();
  r.noisy.pop_back();
  EXPECT_THROW(EncodeRecording(r), RecordingError);
  r = SmallRecording();
  r.header.fps = 0.0;
  EXPECT_THROW(EncodeRecording(r), RecordingError);
  r = SmallRecording();
  r.header.phase_starts = {0, 5, 3, 7, 8};
  EXPECT_THROW(EncodeRecording(r), RecordingError);
  r = SmallRecording();
  r.clean[2].object.q_wxyz = {2.0, 0.0, 0.0, 0.0};
  try {
    EncodeRecording(r);
    ADD_FAILURE() << "an invalid frame was written";
  } catch (const RecordingError& e) {
    EXPECT_NE(std::string(e.what()).find("clean frame 2"), std::string::npos) << e.what();
  }
}

TEST(RecordingTest, NamedPhasesRoundTripAndLocateFrames) {
  Recording r = SmallRecording();
  r.header.phase_starts = {0, 2, 4, 6, 7, 8};
  r.header.phase_names = {"approach", "grasp", "regrasp", "hold", "release", "retreat"};
  const Recording back = DecodeRecording(EncodeRecording(r), "named phases");
  EXPECT_EQ(back.header.phase_names, r.header.phase_names);
  EXPECT_EQ(back.header.phase_starts, r.header.phase_starts);
  EXPECT_EQ(PhaseOfFrame(back.header, 3), Phase::kGrasp);
  EXPECT_EQ(PhaseOfFrame(back.header, 4), Phase::kRegrasp);
  EXPECT_EQ(PhaseOfFrame(back.header, 6), Phase::kHold);
  EXPECT_EQ(PhaseOfFrame(back.header, 9), Phase::kRetreat);
  EXPECT_EQ(PhaseStart(back.header, Phase::kHold), 6);
  const std::vector<Phase> each = FramePhases(back.header, 10);
  ASSERT_EQ(each.size(), 10u);
  for (std::int64_t t = 0; t < 10; ++t) {
    EXPECT_EQ(each[static_cast<std::size_t>(t)], PhaseOfFrame(back.header, t)) << t;
  }
  EXPECT_EQ(each[5], Phase::kRegrasp);
  EXPECT_EQ(FramePhases(back.header, 3).size(), 3u);
  RecordingHeader live;
  EXPECT_TRUE(FramePhases(live, 10).empty());
  // Without names the phases are the base five, and there is no regrasp.
  const Recording base = SmallRecording();
  EXPECT_EQ(PhaseOfFrame(base.header, 5), Phase::kHold);
  EXPECT_EQ(PhaseStart(base.header, Phase::kHold), 5);
  EXPECT_FALSE(PhaseStart(base.header, Phase::kRegrasp).has_value());
}

TEST(RecordingTest, RejectsPhaseNamesOutOfOrderOrUnknown) {
  const auto rejects = [](std::vector<std::int64_t> starts, std::vector<std::string> names,
                          const std::string& expected) {
    Recording r = SmallRecording();
    r.header.phase_starts = std::move(starts);
    r.header.phase_names = std::move(names);
    try {
      EncodeRecording(r);
      ADD_FAILURE() << "accepted phases " << ::testing::PrintToString(r.header.phase_names);
    } catch (const RecordingError& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  rejects({0, 2, 4, 6, 7, 8}, {"approach", "grasp", "slide", "hold", "release", "retreat"},
          "unknown phase 'slide'");
  rejects({0, 2, 4, 6, 7, 8}, {"approach", "regrasp", "grasp", "hold", "release", "retreat"},
          "phase_names must be");
  rejects({0, 2, 4, 6, 7}, {"approach", "grasp", "hold", "release", "retreat", "retreat"},
          "5 entries for 6 phases");
  rejects({}, {"approach"}, "phase_names without phase_starts");
}

// --- Synthesis --------------------------------------------------------------------------------

/// Sequences synthesised once over train, val and test families, both sides.
class SynthTest : public ::testing::Test {
 protected:
  struct Case {
    std::shared_ptr<GraspTarget> target;
    std::string stream;
    std::uint64_t seed;
    SyntheticSequence sequence;
  };

  static void SetUpTestSuite() {
    device_ = new RayDevice();
    synthesizer_ = new SequenceSynthesizer(HandModel::Default(), {});
    cases_ = new std::vector<Case>();
    const ObjectFamily families[] = {ObjectFamily::kSphere,   ObjectFamily::kRoundedBox,
                                     ObjectFamily::kCylinder, ObjectFamily::kTorus,
                                     ObjectFamily::kMug,      ObjectFamily::kBottle,
                                     ObjectFamily::kBowl,     ObjectFamily::kCone};
    for (int i = 0; cases_->size() < kNumSequences; ++i) {
      auto target = std::make_shared<GraspTarget>(
          *device_, MakeObject(families[i % std::size(families)], kSeed + i));
      const std::string stream = "seq" + std::to_string(i);
      auto sequence = synthesizer_->Generate(*target, stream, kSeed + 100 + i);
      if (sequence) cases_->push_back({target, stream, kSeed + 100 + i, std::move(*sequence)});
    }
  }
  static void TearDownTestSuite() {
    delete cases_;
    delete synthesizer_;
    delete device_;
  }

  static RayDevice* device_;
  static SequenceSynthesizer* synthesizer_;
  static std::vector<Case>* cases_;
};
RayDevice* SynthTest::device_ = nullptr;
SequenceSynthesizer* SynthTest::synthesizer_ = nullptr;
std::vector<SynthTest::Case>* SynthTest::cases_ = nullptr;

TEST_F(SynthTest, SameSeedSameBytes) {
  const Case& c = cases_->front();
  const auto again = synthesizer_->Generate(*c.target, c.stream, c.seed);
  ASSERT_TRUE(again);
  EXPECT_EQ(Bytes(again->frames), Bytes(c.sequence.frames));
  // Another seed gives another sequence (some seeds find no grasp: the next that does).
  std::optional<SyntheticSequence> other;
  for (std::uint64_t seed = c.seed + 1000; !other && seed < c.seed + 1020; ++seed) {
    other = synthesizer_->Generate(*c.target, c.stream, seed);
  }
  ASSERT_TRUE(other);
  EXPECT_NE(Bytes(other->frames), Bytes(c.sequence.frames));
}

TEST_F(SynthTest, FramesAreValidAndTimed) {
  const auto& o = synthesizer_->options();
  for (const Case& c : *cases_) {
    const auto& frames = c.sequence.frames;
    EXPECT_GE(frames.size(), static_cast<std::size_t>(std::floor(o.min_duration_s * o.fps)));
    EXPECT_LE(frames.size(), static_cast<std::size_t>(std::ceil(o.max_duration_s * o.fps)));
    for (std::size_t i = 0; i < frames.size(); ++i) {
      EXPECT_FALSE(transports::Validate(frames[i]).has_value());
      EXPECT_EQ(frames[i].seq, i);
      EXPECT_EQ(frames[i].hand.side, c.sequence.side);
      EXPECT_EQ(frames[i].object.id, c.target->object().id);
    }
    ASSERT_EQ(c.sequence.phases.size(), c.sequence.phase_starts.size());
    for (std::size_t p = 1; p < c.sequence.phase_starts.size(); ++p) {
      EXPECT_GT(c.sequence.phase_starts[p], c.sequence.phase_starts[p - 1]);
    }
  }
}

TEST_F(SynthTest, PhasesStartWithoutContactAndHoldInContact) {
  for (const Case& c : *cases_) {
    const RayScene& object = c.target->scene(Side::kRight);
    const auto& frames = c.sequence.frames;
    const double first = NearestDistance(HandInObject(frames.front()), object);
    EXPECT_GT(first, kContactDistanceM) << c.target->object().id;
    RecordingHeader header;
    DescribePhases(c.sequence, header);
    const auto hold = static_cast<std::size_t>(*PhaseStart(header, Phase::kHold));
    EXPECT_LE(NearestDistance(HandInObject(frames[hold]), object), kContactDistanceM);
    EXPECT_GT(NearestDistance(HandInObject(frames.back()), object), kContactDistanceM);
  }
}

TEST_F(SynthTest, CleanStreamPenetratesAtMostOneMillimetre) {
  for (const Case& c : *cases_) {
    const RayScene& object = c.target->scene(Side::kRight);
    for (std::size_t i = 0; i < c.sequence.frames.size(); i += kPenetrationFrameStride) {
      const PenetrationDepth pen =
          ComputePenetrationDepth(HandInObject(c.sequence.frames[i]), object);
      EXPECT_LE(pen.max_mm, kMaxPenetrationMm) << c.target->object().id << " frame " << i;
    }
  }
}

TEST_F(SynthTest, HeldGraspsPassTheAcceptanceRules) {
  // The held hand of every sequence, measured again on the object itself (the left hands'
  // sequences were planned on its mirror image): the planner's acceptance holds for both sides.
  const HandAnatomy anatomy(HandModel::Default());
  const GraspQualityOptions& rules = synthesizer_->options().planner.quality;
  for (const Case& c : *cases_) {
    const HandParams right =
        c.sequence.side == Side::kLeft ? Mirrored(c.sequence.hand_in_obj) : c.sequence.hand_in_obj;
    const GraspQuality q = EvaluateGrasp(anatomy, right, c.target->scene(c.sequence.side),
                                         *device_, c.sequence.grasp, rules);
    EXPECT_TRUE(Accepted(q, c.sequence.grasp, rules))
        << c.target->object().id << " " << GraspTypeName(c.sequence.grasp);
    if (RequiresPalm(c.sequence.grasp)) {
      EXPECT_TRUE(q.palm_contact) << c.target->object().id;
    }
    if (RequiresForceClosure(c.sequence.grasp)) {
      EXPECT_TRUE(q.force_closure) << c.target->object().id;
    }
    EXPECT_EQ(q.num_dorsal_contact_vertices, 0);
    EXPECT_LE(q.self_penetration_m, rules.max_self_penetration_m);
  }
}

TEST(RegraspTest, TheHandLetsGoAndHoldsASecondGraspWhileTheObjectRests) {
  const RayDevice device;
  SequenceSynthesizer::Options options;
  options.regrasp_probability = 1.0;
  const SequenceSynthesizer synthesizer(HandModel::Default(), options);
  int regrasps = 0;
  for (ObjectFamily family : {ObjectFamily::kCylinder, ObjectFamily::kMug, ObjectFamily::kBottle}) {
    const GraspTarget target(device, MakeObject(family, kSeed));
    std::optional<SyntheticSequence> sequence;
    for (std::uint64_t seed = kSeed; seed < kSeed + 30; ++seed) {
      sequence = synthesizer.Generate(target, "regrasp", seed);
      if (sequence && std::count(sequence->phases.begin(), sequence->phases.end(),
                                 Phase::kRegrasp) == 1) {
        break;
      }
    }
    if (!sequence || std::count(sequence->phases.begin(), sequence->phases.end(),
                                Phase::kRegrasp) == 0) {
      continue;
    }
    ++regrasps;
    EXPECT_NE(sequence->grasp, GraspType::kPalmSupport);
    RecordingHeader header;
    DescribePhases(*sequence, header);
    ASSERT_NO_THROW(EncodeRecording({header, sequence->frames, sequence->frames}));
    const auto begin = static_cast<std::size_t>(*PhaseStart(header, Phase::kRegrasp));
    const auto end = static_cast<std::size_t>(*PhaseStart(header, Phase::kHold));
    ASSERT_GT(end, begin);
    const auto& frames = sequence->frames;
    const RayScene& object = target.scene(Side::kRight);
    // The object rests, the hand never sinks in, and midway it is off the surface.
    for (std::size_t i = begin; i < end; ++i) {
      EXPECT_EQ(frames[i].object.t, frames[begin].object.t);
      EXPECT_EQ(frames[i].object.q_wxyz, frames[begin].object.q_wxyz);
      const Points3f hand = HandInObject(frames[i]);
      EXPECT_LE(ComputePenetrationDepth(hand, object).max_mm, kMaxPenetrationMm)
          << target.object().id << " frame " << i;
    }
    EXPECT_LE(NearestDistance(HandInObject(frames[begin - 1]), object), kContactDistanceM);
    EXPECT_GT(NearestDistance(HandInObject(frames[(begin + end) / 2]), object), kContactDistanceM);
    EXPECT_LE(NearestDistance(HandInObject(frames[end]), object), kContactDistanceM);
    // The second grasp is another grasp: the palm has moved on the object.
    const Points3f first = HandInObject(frames[begin - 1]);
    const Points3f held = HandInObject(frames[end]);
    EXPECT_GT((first.colwise().mean() - held.colwise().mean()).norm(), 0.01f)
        << target.object().id;
  }
  EXPECT_GE(regrasps, 2);
}

TEST(RegraspTest, AGivenTypeIsKeptAndTheDrawIsDeterministic) {
  const RayDevice device;
  const SequenceSynthesizer synthesizer(HandModel::Default(), {});
  EXPECT_EQ(synthesizer.DrawGraspType(7), synthesizer.DrawGraspType(7));
  const GraspTarget target(device, MakeObject(ObjectFamily::kBottle, kSeed));
  std::optional<SyntheticSequence> sequence;
  for (std::uint64_t seed = kSeed; seed < kSeed + 20 && !sequence; ++seed) {
    sequence = synthesizer.Generate(target, "typed", seed, GraspType::kLateral);
  }
  ASSERT_TRUE(sequence);
  EXPECT_EQ(sequence->grasp, GraspType::kLateral);
  EXPECT_EQ(std::count(sequence->phases.begin(), sequence->phases.end(), Phase::kRegrasp) +
                static_cast<long>(kBasePhases.size()),
            static_cast<long>(sequence->phases.size()));
}

TEST_F(SynthTest, LeftHandsMirrorRightHands) {
  const HandModel& model = HandModel::Default();
  int left = 0;
  for (const Case& c : *cases_) {
    if (c.sequence.side != Side::kLeft) continue;
    ++left;
    // The left grasp of the object is the mirror image of a right grasp of the mirrored object.
    const HandParams& left_hand = c.sequence.hand_in_obj;
    const HandParams right_hand = Mirrored(left_hand);
    Points3f mirrored = model.Pose(right_hand).vertices;
    mirrored.col(0) = -mirrored.col(0);
    EXPECT_TRUE(mirrored.isApprox(model.Pose(left_hand).vertices, 1e-6f));
    const int left_touching =
        CountTouchingSegments(model, model.Pose(left_hand).vertices, c.target->scene(Side::kRight),
                              synthesizer_->options().planner.quality.contact_distance_m);
    const int right_touching =
        CountTouchingSegments(model, model.Pose(right_hand).vertices, c.target->scene(Side::kLeft),
                              synthesizer_->options().planner.quality.contact_distance_m);
    EXPECT_EQ(left_touching, c.sequence.num_touching_segments);
    EXPECT_EQ(right_touching, c.sequence.num_touching_segments);
  }
  EXPECT_GT(left, 0);
}

TEST_F(SynthTest, OptionsAreValidated) {
  SequenceSynthesizer::Options o;
  EXPECT_TRUE(o.Validate().ok());
  o.max_duration_s = 1.0;
  const Status s = o.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind("SequenceSynthesizer::Options::max_duration_s = 1. Violated "
                              "constraint: ",
                              0),
            0u)
      << s.message();
  EXPECT_THROW(SequenceSynthesizer(HandModel::Default(), o), std::invalid_argument);
}

// --- Noise ------------------------------------------------------------------------------------

/// Lag-1 autocorrelation of the trans error of x over each sequence, pooled.
double TransErrorAutocorrelation(const std::vector<std::vector<transports::FrameMsg>>& clean,
                                 const std::vector<std::vector<transports::FrameMsg>>& noisy) {
  double num = 0.0, den = 0.0;
  for (std::size_t s = 0; s < clean.size(); ++s) {
    std::vector<double> e;
    for (std::size_t i = 0; i < clean[s].size(); ++i) {
      e.push_back(noisy[s][i].hand.trans[0] - clean[s][i].hand.trans[0]);
    }
    double mean = 0.0;
    for (double x : e) mean += x / static_cast<double>(e.size());
    for (std::size_t i = 0; i < e.size(); ++i) {
      den += (e[i] - mean) * (e[i] - mean);
      if (i > 0) num += (e[i] - mean) * (e[i - 1] - mean);
    }
  }
  return num / den;
}

TEST(NoiseSetTest, AStandardSetIsFoundByItsNameAndAnotherNameIsRefused) {
  for (const NoiseSet& set : StandardNoiseSets()) {
    const NoiseSet found = StandardNoiseSet(set.name);
    EXPECT_EQ(found.name, set.name);
    EXPECT_EQ(found.trans_sigma_m, set.trans_sigma_m);
    EXPECT_EQ(found.articulation_sigma_rad, set.articulation_sigma_rad);
  }
  try {
    StandardNoiseSet("T0.05");
    FAIL() << "an unknown name was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'T0.05'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("T0.01, T0.02, R-low, R-high, B, tracker"),
              std::string::npos)
        << e.what();
  }
}

TEST_F(SynthTest, TranslationNoiseHasItsSigma) {
  for (const char* name : {"T0.01", "T0.02"}) {
    const NoiseSet set = StandardNoiseSet(name);
    double sum_sq = 0.0;
    std::int64_t count = 0;
    for (std::size_t k = 0; k < cases_->size(); ++k) {
      const auto& clean = (*cases_)[k].sequence.frames;
      const auto noisy = ApplyNoise(set, clean, 30.0, kSeed + k);
      for (std::size_t i = 0; i < clean.size(); ++i) {
        for (int a = 0; a < 3; ++a) {
          const double e = noisy[i].hand.trans[a] - clean[i].hand.trans[a];
          sum_sq += e * e;
          ++count;
        }
        EXPECT_EQ(noisy[i].hand.pose, clean[i].hand.pose);
        EXPECT_EQ(noisy[i].object.t, clean[i].object.t);
      }
    }
    EXPECT_NEAR(std::sqrt(sum_sq / count), set.trans_sigma_m,
                kSigmaRelativeTolerance * set.trans_sigma_m)
        << name;
  }
}

TEST_F(SynthTest, ArticulationSigmasReproduceThePapersRawMpjpe) {
  const HandModel& model = HandModel::Default();
  const std::pair<const char*, double> targets[] = {{"R-low", kRLowTargetMpjpeMm},
                                                    {"R-high", kRHighTargetMpjpeMm}};
  for (const auto& [name, target] : targets) {
    double sum = 0.0;
    for (std::size_t k = 0; k < cases_->size(); ++k) {
      const auto& clean = (*cases_)[k].sequence.frames;
      sum += MeanKeypointMpjpeMm(model, clean,
                                 ApplyNoise(StandardNoiseSet(name), clean, 30.0, kSeed + k));
    }
    const double mpjpe = sum / static_cast<double>(cases_->size());
    EXPECT_NEAR(mpjpe, target, kCalibrationRelativeTolerance * target) << name;
  }
  // The calibration itself lands on the shipped constants.
  std::vector<HandParams> hands;
  for (const Case& c : *cases_) {
    for (std::size_t i = 0; i < c.sequence.frames.size(); i += 4)
      hands.push_back(c.sequence.frames[i].hand);
  }
  EXPECT_NEAR(CalibrateArticulationSigma(model, hands, kRLowTargetMpjpeMm, kSeed),
              kRLowArticulationSigmaRad, kCalibrationRelativeTolerance * kRLowArticulationSigmaRad);
  EXPECT_NEAR(CalibrateArticulationSigma(model, hands, kRHighTargetMpjpeMm, kSeed),
              kRHighArticulationSigmaRad,
              kCalibrationRelativeTolerance * kRHighArticulationSigmaRad);
}

TEST_F(SynthTest, TrackerNoiseIsTemporallyCorrelatedAndIidIsNot) {
  std::vector<std::vector<transports::FrameMsg>> clean, tracker, iid;
  for (std::size_t k = 0; k < cases_->size(); ++k) {
    clean.push_back((*cases_)[k].sequence.frames);
    tracker.push_back(ApplyNoise(StandardNoiseSet("tracker"), clean.back(), 30.0, kSeed + k));
    iid.push_back(ApplyNoise(StandardNoiseSet("T0.01"), clean.back(), 30.0, kSeed + k));
  }
  EXPECT_GT(TransErrorAutocorrelation(clean, tracker), kMinTrackerAutocorrelation);
  EXPECT_LT(std::abs(TransErrorAutocorrelation(clean, iid)), kMaxIidAutocorrelation);

  // Dropouts repeat the previous output with the clock advancing.
  int repeated = 0;
  for (std::size_t s = 0; s < tracker.size(); ++s) {
    for (std::size_t i = 1; i < tracker[s].size(); ++i) {
      EXPECT_EQ(tracker[s][i].seq, clean[s][i].seq);
      EXPECT_EQ(tracker[s][i].t_ns, clean[s][i].t_ns);
      if (tracker[s][i].hand.trans == tracker[s][i - 1].hand.trans) ++repeated;
    }
  }
  EXPECT_GT(repeated, 0);
}

TEST(NoiseTest, SetsAreValidated) {
  NoiseSet set;
  set.name = "x";
  set.trans_sigma_m = -1.0;
  const Status s = set.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), "NoiseSet::trans_sigma_m = -1. Violated constraint: >= 0 and finite");
  EXPECT_THROW(ApplyNoise(set, {}, 30.0, kSeed), std::invalid_argument);
}

// --- Dataset ----------------------------------------------------------------------------------

TEST(DatasetTest, TinyDatasetIsDeterministicAndReadable) {
  DatasetOptions options;
  options.seed = kSeed;
  options.train = {2, 1, {"sphere"}};
  options.val = {1, 1, {"bowl"}};
  options.test = {1, 1, {"mug"}};
  const auto a = TempPath("dataset_a"), b = TempPath("dataset_b");
  options.num_threads = 1;
  const DatasetSummary summary = GenerateDataset(options, HandModel::Default(), a);
  options.num_threads = 2;
  GenerateDataset(options, HandModel::Default(), b);
  EXPECT_EQ(summary.num_recordings, 4 * 6);
  for (const char* set : {"T0.01", "T0.02", "R-low", "R-high", "B", "tracker"}) {
    const auto rel = std::filesystem::path("train") / set / "train_00001.tochrec";
    const Recording ra = ReadRecording(a / rel);
    const Recording rb = ReadRecording(b / rel);
    EXPECT_EQ(EncodeRecording(ra), EncodeRecording(rb)) << set;
    EXPECT_EQ(ra.header.noise_set, set);
    const Mesh mesh = ReadMesh(a / ra.header.object_mesh);
    EXPECT_EQ(mesh.num_vertices(), ra.header.object_num_vertices);
    EXPECT_EQ(mesh.num_faces(), ra.header.object_num_faces);
  }
  EXPECT_TRUE(std::filesystem::exists(a / "manifest.json"));
  std::filesystem::remove_all(a);
  std::filesystem::remove_all(b);

  options.train.families = {"teapot"};
  const Status s = options.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(
      s.message().rfind("DatasetOptions::train.families = 'teapot'. Violated constraint: ", 0), 0u)
      << s.message();
}

}  // namespace
}  // namespace toch::replay
