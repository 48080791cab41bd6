#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <string>

#include "network_query.h"
#include "toch/core/primitives.h"
#include "toch/core/sampling.h"
#include "toch/filter/denoiser.h"
#include "toch/filter/field_dataset.h"
#include "toch/filter/training.h"

namespace toch::filter {
namespace {

constexpr uint64_t kSeed = 11;
constexpr int kFrames = 40;
constexpr int kWindow = 8;
constexpr int kTrainSteps = 40;
constexpr int kEvalPoints = 600;
constexpr float kObjectRadius = 0.04f;
constexpr float kStepTolerance = 1e-4f;  // Step vs the unrolled window (float reassociation).
constexpr float kProbTolerance = 1e-5f;

/// The sphere's centre in the rest hand's frame: the sphere lies against the palm side.
const Vec3f kSphereInHand(-0.09f, -0.07f, 0.0f);

std::filesystem::path TempPath(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / "toch_filter_network_test";
  std::filesystem::create_directories(dir);
  return dir / name;
}

/// The decoders: the authors', one that reads its input, and one that reads its input's trace too.
enum class Decoder { kAuthors, kReadsInput, kTraced };

std::string DecoderName(Decoder decoder) {
  switch (decoder) {
    case Decoder::kAuthors:
      return "AuthorsDecoder";
    case Decoder::kReadsInput:
      return "ReadsInput";
    case Decoder::kTraced:
      return "Traced";
  }
  return "";
}

/// A tiny network: fast enough to train for a few steps in a test.
NetworkOptions TinyNetwork(NetworkVariant variant, Decoder decoder = Decoder::kAuthors) {
  NetworkOptions n;
  n.variant = variant;
  n.decoder_reads_input = decoder != Decoder::kAuthors;
  n.trace_decay = decoder == Decoder::kTraced ? 0.8 : 0.0;
  n.encoder_widths = {8, 16};
  n.encoder_gru_hidden = 16;
  n.latent_dim = 8;
  n.decoder_gru_hidden = 16;
  n.decoder_widths = {16, 8};
  n.head_width = 8;
  n.encoder_points = 64;
  n.query_points = 96;
  n.query_radius = 0.03;
  return n;
}

Eigen::Isometry3d WorldObject(double t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3 + 0.2 * t, Vec3d(0.2, 1.0, 0.3).normalized()).matrix();
  T.translation() = Vec3d(0.4, -0.1, 0.8) + 0.05 * Vec3d(t, 0.5 * t, 0.0);
  return T;
}

/// A hand that moves about the sphere and flexes its fingers, and a noisy tracking of it.
TrackedSequence MakeSequence(int object, int frames, uint64_t seed, double wrist_far_from = 1e9) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  const Vec3d wrist = HandModel::Default().Pose(HandParams{}).keypoints.row(0).transpose();
  TrackedSequence s;
  s.name = "synthetic" + std::to_string(seed);
  s.object = object;
  for (int i = 0; i < frames; ++i) {
    const double t = i / 30.0;
    TrackedFrame clean;
    // In the object's frame the hand's rest frame sits at -kSphereInHand, moving a little.
    const Vec3d hand_in_obj =
        -kSphereInHand.cast<double>() + Vec3d(0.01 * std::sin(3 * t), 0.008 * std::cos(2 * t),
                                              i >= wrist_far_from ? 0.3 : 0.005 * std::sin(5 * t));
    for (int j = 1; j < 16; ++j) clean.hand.pose[3 * j + 2] = 0.2 + 0.15 * std::sin(2 * t + j);
    clean.T_world_object = WorldObject(t);
    // The global rotation turns about the rest wrist J0, so trans = T·p + (R − I)·J0.
    const Eigen::Matrix3d R = clean.T_world_object.linear();
    const Vec3d trans_world =
        clean.T_world_object * hand_in_obj + (R - Eigen::Matrix3d::Identity()) * wrist;
    const Eigen::AngleAxisd global(R);
    for (int a = 0; a < 3; ++a) {
      clean.hand.pose[a] = global.angle() * global.axis()(a);
      clean.hand.trans[a] = trans_world(a);
    }
    TrackedFrame noisy = clean;
    for (int a = 0; a < 3; ++a) noisy.hand.trans[a] += 0.01 * noise(rng);
    for (int j = 3; j < 48; ++j) noisy.hand.pose[j] += 0.1 * noise(rng);
    s.clean.push_back(clean);
    s.noisy.push_back(noisy);
  }
  return s;
}

FieldDatasetOptions DatasetOptions() {
  FieldDatasetOptions o;
  o.object_samples = 1500;
  o.window = kWindow;
  o.stride = 4;
  o.query_radius = 0.03;
  return o;
}

/// A dataset of one sphere and two sequences.
FieldDataset MakeDataset() {
  FieldDataset data(DatasetOptions(), HandModel::Default());
  const int sphere = data.AddObject("sphere", MakeSphere(kObjectRadius, 24, 48));
  data.AddSequence(MakeSequence(sphere, kFrames, kSeed));
  data.AddSequence(MakeSequence(sphere, kFrames, kSeed + 1));
  return data;
}

TrainOptions TinyTraining(NetworkVariant variant, Decoder decoder = Decoder::kAuthors) {
  TrainOptions o;
  o.network = TinyNetwork(variant, decoder);
  o.batch.batch_size = 2;
  o.batch.time_reversal_probability = variant == NetworkVariant::kOffline ? 0.5 : 0.0;
  o.learning_rate = 3e-3;
  o.restart_period = 1000;
  o.seed = kSeed;
  o.num_threads = 1;  // Tiny matmuls: a second thread only adds synchronisation.
  return o;
}

/// The noisy fields of `data`'s first run at the first `kEvalPoints` samples.
struct Window {
  ObjectGeometry object;
  std::vector<FieldFrame> frames;
};

Window FirstRun(const FieldDataset& data, int frames) {
  Window w;
  const FieldRun& run = data.runs().front();
  w.object = ObjectGeometry::FromSamples(data.object_mesh(run.object),
                                         data.object_samples(run.object), kEvalPoints);
  for (int t = 0; t < frames; ++t) w.frames.push_back(run.frames.at(t).noisy.ToField(kEvalPoints));
  return w;
}

void ExpectValid(const DenoisedField& f, int n) {
  ASSERT_EQ(f.size(), n);
  ASSERT_EQ(f.d.size(), n);
  ASSERT_EQ(f.y.rows(), n);
  std::vector<uint8_t> queried(n, 0);
  for (int i : f.queried) {
    ASSERT_GE(i, 0);
    ASSERT_LT(i, n);
    queried[i] = 1;
  }
  for (int i = 0; i < n; ++i) {
    ASSERT_TRUE(std::isfinite(f.c_prob(i)) && std::isfinite(f.d(i)) && f.y.row(i).allFinite());
    ASSERT_GE(f.c_prob(i), 0.0f);
    ASSERT_LE(f.c_prob(i), 1.0f);
    if (!queried[i]) {
      ASSERT_EQ(f.c_prob(i), 0.0f);
    }
  }
}

TEST(FilterNetworkTest, TheQueryRegionIsEveryPointWithinTheRadiusOfAContact) {
  const SurfaceSamples samples = SampleSurface(MakeSphere(0.05f, 24, 48), 1500, 7);
  constexpr double kRadius = 0.02;
  const internal::QueryRegion region(samples.points, kRadius);
  std::mt19937_64 rng(11);
  std::bernoulli_distribution contact(0.01);
  std::vector<uint8_t> c(samples.size());
  for (uint8_t& x : c) x = contact(rng) ? 1 : 0;
  std::vector<uint8_t> expected(samples.size(), 0);
  for (int i = 0; i < samples.size(); ++i) {
    if (!c[i]) continue;
    for (int j = 0; j < samples.size(); ++j) {
      if ((samples.points.row(j) - samples.points.row(i)).squaredNorm() <= kRadius * kRadius) {
        expected[j] = 1;
      }
    }
  }
  const std::vector<uint8_t> mask = region.Mask(c);
  EXPECT_EQ(mask, expected);
  const int selected = static_cast<int>(std::count(mask.begin(), mask.end(), 1));
  EXPECT_GT(selected, 0);
  EXPECT_LT(selected, samples.size());
}

TEST(FilterNetworkTest, DistanceWeightsMatchEq4) {
  const std::vector<float> d = {0.01f, -0.02f, 0.05f, 0.0f, 0.08f};
  const std::vector<float> c = {1, 1, 0, 1, 1};
  const double scale = 10.0;
  double sum = 0.0;
  int n = 0;
  for (size_t j = 0; j < d.size(); ++j) {
    if (c[j] == 0) continue;
    sum += std::exp(-std::abs(scale * d[j]));
    ++n;
  }
  const std::vector<float> w = DistanceWeights(d, c, scale);
  ASSERT_EQ(w.size(), d.size());
  double total = 0.0;
  for (size_t j = 0; j < d.size(); ++j) {
    const double expected = c[j] ? n * std::exp(-std::abs(scale * d[j])) / sum : 0.0;
    EXPECT_NEAR(w[j], expected, 1e-6) << j;
    total += w[j];
  }
  EXPECT_NEAR(total, n, 1e-5);  // The weights of a frame sum to its count of correspondences.
}

TEST(FilterNetworkTest, OptionsRoundTripThroughJsonAndValidate) {
  NetworkOptions o = TinyNetwork(NetworkVariant::kOffline, Decoder::kTraced);
  const NetworkOptions back = NetworkOptions::FromJson(o.ToJson());
  EXPECT_EQ(back.ToJson(), o.ToJson());
  EXPECT_EQ(back.variant, NetworkVariant::kOffline);
  EXPECT_TRUE(back.decoder_reads_input);
  EXPECT_EQ(back.trace_decay, 0.8);
  // Weights written before the options existed hold the authors' decoder, without a trace.
  std::string old = o.ToJson();
  for (const std::string key : {"\"decoder_reads_input\":true,", "\"trace_decay\":0.8,"}) {
    ASSERT_NE(old.find(key), std::string::npos) << key;
    old.erase(old.find(key), key.size());
  }
  EXPECT_FALSE(NetworkOptions::FromJson(old).decoder_reads_input);
  EXPECT_EQ(NetworkOptions::FromJson(old).trace_decay, 0.0);
  // The trace is residual on the input, so it needs a decoder that reads it; a decay is < 1.
  NetworkOptions traced = TinyNetwork(NetworkVariant::kStreaming, Decoder::kTraced);
  traced.decoder_reads_input = false;
  EXPECT_NE(traced.Validate().message().find("needs decoder_reads_input"), std::string::npos);
  traced = TinyNetwork(NetworkVariant::kStreaming, Decoder::kTraced);
  traced.trace_decay = 1.0;
  EXPECT_NE(traced.Validate().message().find("trace_decay = 1"), std::string::npos);
  o.decoder_widths = {16, 0};
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_NE(o.Validate().message().find("decoder_widths[1] = 0"), std::string::npos);
  TrainOptions t = TinyTraining(NetworkVariant::kStreaming);
  t.batch.time_reversal_probability = 0.5;
  EXPECT_FALSE(t.Validate().ok());  // A causal model must not see reversed time.
}

TEST(FilterNetworkTest, DatasetDropsFarFramesAndCutsWindows) {
  FieldDataset data(DatasetOptions(), HandModel::Default());
  const int sphere = data.AddObject("sphere", MakeSphere(kObjectRadius, 24, 48));
  // From frame 25 on, the hand is 0.3 m away: those frames are dropped.
  EXPECT_EQ(data.AddSequence(MakeSequence(sphere, kFrames, kSeed, 25)), 25);
  ASSERT_EQ(data.runs().size(), 1u);
  EXPECT_EQ(data.num_frames_seen(), kFrames);
  // Starts 0, 4, ..., 16 and one ending at frame 24.
  EXPECT_EQ(data.num_windows(), 6);
  const FieldPair& frame = data.runs()[0].frames[0];
  EXPECT_GT(frame.clean.index.size(), 50u);
  EXPECT_GT(frame.noisy.index.size(), 50u);
  for (float d : frame.clean.d) EXPECT_LE(d, DatasetOptions().max_distance);

  std::mt19937_64 rng(kSeed);
  const FieldBatch b = data.DrawBatch({}, TinyNetwork(NetworkVariant::kStreaming), rng);
  EXPECT_EQ(b.encoder_inputs.size(), size_t(8) * kWindow * 64 * kEncoderInputs);
  double valid = 0, positive = 0;
  for (size_t i = 0; i < b.query_valid.size(); ++i) {
    valid += b.query_valid[i];
    positive += b.target_c[i];
    EXPECT_LE(b.target_c[i], b.query_valid[i]);
  }
  EXPECT_GT(valid, 0);
  EXPECT_GT(positive, 0);
}

TEST(FilterNetworkTest, TinyModelLossFalls) {
  const FieldDataset data = MakeDataset();
  for (NetworkVariant variant : {NetworkVariant::kStreaming, NetworkVariant::kOffline}) {
    for (Decoder decoder : {Decoder::kAuthors, Decoder::kReadsInput, Decoder::kTraced}) {
      Trainer trainer(TinyTraining(variant, decoder));
      std::mt19937_64 rng(kSeed);
      const FieldBatch batch =
          data.DrawBatch(trainer.options().batch, trainer.options().network, rng);
      const LossTerms before = trainer.Loss(batch);
      for (int i = 0; i < kTrainSteps; ++i) trainer.Step(batch);
      const LossTerms after = trainer.Loss(batch);
      EXPECT_TRUE(std::isfinite(after.total));
      EXPECT_LT(after.total, 0.7 * before.total)
          << NetworkVariantName(variant) << " " << DecoderName(decoder);
      EXPECT_EQ(trainer.step(), kTrainSteps);
    }
  }
  // A batch whose arrays do not match its shape is refused, naming the array.
  Trainer trainer(TinyTraining(NetworkVariant::kStreaming, Decoder::kTraced));
  std::mt19937_64 rng(kSeed);
  FieldBatch bad = data.DrawBatch(trainer.options().batch, trainer.options().network, rng);
  bad.query_trace.pop_back();
  try {
    trainer.Step(bad);
    ADD_FAILURE() << "a short query_trace was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("query_trace"), std::string::npos) << e.what();
  }
}

TEST(FilterNetworkTest, BatchCarriesTheNoisyFieldAtEachQuery) {
  const FieldDataset data = MakeDataset();
  std::mt19937_64 rng(kSeed);
  const FieldBatch b =
      data.DrawBatch({}, TinyNetwork(NetworkVariant::kStreaming, Decoder::kReadsInput), rng);
  ASSERT_EQ(b.query_field.size(), b.query_valid.size() * kQueryField);
  int with_input = 0;
  for (size_t q = 0; q < b.query_valid.size(); ++q) {
    const float* f = b.query_field.data() + q * kQueryField;
    if (b.query_valid[q] == 0.0f) {
      for (int a = 0; a < kQueryField; ++a) EXPECT_EQ(f[a], 0.0f);  // Padding stays zero.
      continue;
    }
    EXPECT_TRUE(f[0] == 0.0f || f[0] == 1.0f);
    if (f[0] == 1.0f) {
      ++with_input;
      EXPECT_LE(std::abs(f[4]), DatasetOptions().max_distance);
    }
  }
  EXPECT_GT(with_input, 0);
}

TEST(FilterNetworkTest, UntrainedDecoderThatReadsTheInputReturnsIt) {
  const FieldDataset data = MakeDataset();
  const auto path = TempPath("untrained_reads_input.pt");
  Trainer(TinyTraining(NetworkVariant::kStreaming, Decoder::kReadsInput)).SaveWeights(path);
  const Window w = FirstRun(data, 1);
  StreamingDenoiser denoiser(path);
  denoiser.SetObject(w.object);
  const DenoisedField out = denoiser.Step(w.frames[0]);
  int checked = 0;
  for (int i : out.queried) {
    if (!w.frames[0].c[i]) continue;
    EXPECT_NEAR(out.d(i), w.frames[0].d(i), 1e-7f) << i;
    EXPECT_LE((out.y.row(i) - w.frames[0].y.row(i)).cwiseAbs().maxCoeff(), 1e-7f) << i;
    ++checked;
  }
  EXPECT_GT(checked, 0);
}

TEST(FilterNetworkTest, DecoderThatReadsTheInputIsResidualOnIt) {
  const FieldDataset data = MakeDataset();
  Trainer trainer(TinyTraining(NetworkVariant::kStreaming, Decoder::kReadsInput));
  trainer.Step(data);
  const auto path = TempPath("reads_input.pt");
  trainer.SaveWeights(path);
  const Window w = FirstRun(data, 1);
  StreamingDenoiser a(path), b(path);
  a.SetObject(w.object);
  b.SetObject(w.object);
  const DenoisedField before = a.Step(w.frames[0]);
  ASSERT_FALSE(before.queried.empty());
  // Move the input's d and y at every point with an input correspondence. Residual outputs
  // move by exactly as much, plus whatever the correction's change is; it cannot cancel the
  // shift at every query.
  constexpr float kShift = 0.01f;
  FieldFrame shifted = w.frames[0];
  int moved = 0;
  for (int i = 0; i < shifted.size(); ++i) {
    if (!shifted.c[i]) continue;
    shifted.d(i) += kShift;
    shifted.y.row(i).array() += kShift;
  }
  const DenoisedField after = b.Step(shifted);
  ASSERT_EQ(after.queried, before.queried);
  for (int i : before.queried) {
    if (w.frames[0].c[i] && std::abs(after.d(i) - before.d(i)) > 0.5f * kShift) ++moved;
  }
  EXPECT_GT(moved, static_cast<int>(before.queried.size()) / 4);
}

class StreamingStepTest : public ::testing::TestWithParam<Decoder> {};

TEST_P(StreamingStepTest, EqualsTheUnrolledWindowAndIsCausal) {
  const FieldDataset data = MakeDataset();
  Trainer trainer(TinyTraining(NetworkVariant::kStreaming, GetParam()));
  for (int i = 0; i < 5; ++i) trainer.Step(data);
  const auto path = TempPath("streaming_" + DecoderName(GetParam()) + ".pt");
  trainer.SaveWeights(path);

  const Window w = FirstRun(data, kWindow);
  StreamingDenoiser stream(path);
  stream.SetObject(w.object);
  OfflineDenoiser unrolled(path);
  const std::vector<DenoisedField> whole = unrolled.Run(w.object, w.frames);
  ASSERT_EQ(whole.size(), w.frames.size());
  for (size_t t = 0; t < w.frames.size(); ++t) {
    const DenoisedField step = stream.Step(w.frames[t]);
    ExpectValid(step, kEvalPoints);
    EXPECT_EQ(step.queried, whole[t].queried);
    EXPECT_LE((step.c_prob - whole[t].c_prob).cwiseAbs().maxCoeff(), kStepTolerance) << t;
    EXPECT_LE((step.d - whole[t].d).cwiseAbs().maxCoeff(), kStepTolerance) << t;
    EXPECT_LE((step.y - whole[t].y).cwiseAbs().maxCoeff(), kStepTolerance) << t;
  }

  // Causality: changing the frames from `kCut` on leaves the earlier outputs as they were.
  constexpr int kCut = kWindow / 2;
  const Window later = FirstRun(data, 2 * kWindow);
  std::vector<FieldFrame> changed = w.frames;
  for (int t = kCut; t < kWindow; ++t) changed[t] = later.frames[kWindow + t];
  const std::vector<DenoisedField> out = unrolled.Run(w.object, changed);
  for (int t = 0; t < kCut; ++t) {
    EXPECT_LE((out[t].c_prob - whole[t].c_prob).cwiseAbs().maxCoeff(), kProbTolerance) << t;
    EXPECT_LE((out[t].d - whole[t].d).cwiseAbs().maxCoeff(), kProbTolerance) << t;
  }
  double later_change = 0.0;
  for (int t = kCut; t < kWindow; ++t) {
    later_change += (out[t].c_prob - whole[t].c_prob).cwiseAbs().sum();
  }
  EXPECT_GT(later_change, 0.0);

  // After a reset the stream starts over.
  stream.Reset();
  const DenoisedField first = stream.Step(w.frames[0]);
  EXPECT_LE((first.c_prob - whole[0].c_prob).cwiseAbs().maxCoeff(), kStepTolerance);
}

INSTANTIATE_TEST_SUITE_P(FilterNetworkTest, StreamingStepTest,
                         ::testing::Values(Decoder::kAuthors, Decoder::kReadsInput,
                                           Decoder::kTraced),
                         [](const auto& info) { return DecoderName(info.param); });

class OfflineModelTest : public ::testing::TestWithParam<Decoder> {};

TEST_P(OfflineModelTest, GivesFiniteOutputsOfTheRightShape) {
  const FieldDataset data = MakeDataset();
  Trainer trainer(TinyTraining(NetworkVariant::kOffline, GetParam()));
  trainer.Step(data);
  const auto path = TempPath("offline_" + DecoderName(GetParam()) + ".pt");
  trainer.SaveWeights(path);
  EXPECT_THROW(StreamingDenoiser{path}, std::runtime_error);
  OfflineDenoiser offline(path);
  const Window w = FirstRun(data, kWindow);
  const std::vector<DenoisedField> out = offline.Run(w.object, w.frames);
  ASSERT_EQ(out.size(), w.frames.size());
  for (const DenoisedField& f : out) {
    ExpectValid(f, kEvalPoints);
    EXPECT_FALSE(f.queried.empty());
  }
  // Decoding at another object's points needs the input fields there, one per frame.
  EXPECT_THROW(offline.Run(w.object, w.frames, w.object, {}), std::invalid_argument);
  const std::vector<DenoisedField> same = offline.Run(w.object, w.frames, w.object, w.frames);
  EXPECT_LE((same[0].c_prob - out[0].c_prob).cwiseAbs().maxCoeff(), kProbTolerance);
  // The offline model is not causal: a late change reaches the first frame.
  std::vector<FieldFrame> changed = w.frames;
  changed.back() = FirstRun(data, 2 * kWindow).frames.back();
  EXPECT_GT((offline.Run(w.object, changed)[0].c_prob - out[0].c_prob).cwiseAbs().maxCoeff(), 0.0f);
}

INSTANTIATE_TEST_SUITE_P(FilterNetworkTest, OfflineModelTest,
                         ::testing::Values(Decoder::kAuthors, Decoder::kTraced),
                         [](const auto& info) { return DecoderName(info.param); });

/// A tiny streaming trainer after three steps, its weights and checkpoint written to
/// `name`.pt and `name`.ckpt, and a batch to compare losses on.
struct SavedRun {
  Trainer trainer;
  std::filesystem::path weights;
  std::filesystem::path checkpoint;
  FieldBatch batch;
};

SavedRun TrainThreeStepsAndSave(const FieldDataset& data, const std::string& name) {
  SavedRun run{Trainer(TinyTraining(NetworkVariant::kStreaming)),
               TempPath(name + ".pt"),
               TempPath(name + ".ckpt"),
               {}};
  for (int i = 0; i < 3; ++i) run.trainer.Step(data);
  run.trainer.SaveWeights(run.weights);
  run.trainer.SaveCheckpoint(run.checkpoint);
  std::mt19937_64 rng(kSeed);
  run.batch = data.DrawBatch(run.trainer.options().batch, run.trainer.options().network, rng);
  return run;
}

TEST(FilterNetworkTest, WeightsAndCheckpointsRoundTrip) {
  const FieldDataset data = MakeDataset();
  SavedRun run = TrainThreeStepsAndSave(data, "roundtrip");
  Trainer& a = run.trainer;
  const auto& checkpoint = run.checkpoint;
  const FieldBatch& batch = run.batch;
  EXPECT_EQ(ReadNetworkOptions(run.weights).ToJson(), a.options().network.ToJson());

  // The loaded weights give the trainer's own loss on a batch.
  Trainer b(TinyTraining(NetworkVariant::kStreaming));
  b.LoadCheckpoint(checkpoint);
  EXPECT_EQ(b.step(), 3);
  EXPECT_DOUBLE_EQ(b.Loss(batch).total, a.Loss(batch).total);
  // Resumed training continues exactly: same parameters, optimiser state and batches.
  const double next_a = a.Step(data).loss.total;
  const double next_b = b.Step(data).loss.total;
  EXPECT_NEAR(next_a, next_b, 1e-6 * std::abs(next_a));

  EXPECT_THROW(ReadNetworkOptions(TempPath("missing.pt")), std::runtime_error);
  TrainOptions other = TinyTraining(NetworkVariant::kStreaming);
  other.network.head_width = 12;
  Trainer c(other);
  EXPECT_THROW(c.LoadCheckpoint(checkpoint), std::runtime_error);
}

TEST(FilterNetworkTest, AFineTuneStartsFromTheWeightsWithAFreshOptimiser) {
  const FieldDataset data = MakeDataset();
  const SavedRun run = TrainThreeStepsAndSave(data, "finetune");
  const Trainer& a = run.trainer;
  const auto& weights = run.weights;
  const auto& checkpoint = run.checkpoint;
  const FieldBatch& batch = run.batch;
  Trainer fresh(TinyTraining(NetworkVariant::kStreaming));
  Trainer b(TinyTraining(NetworkVariant::kStreaming));
  b.LoadWeights(weights);
  // The parameters are the weights' own; the step count starts again.
  EXPECT_EQ(b.step(), 0);
  EXPECT_DOUBLE_EQ(b.Loss(batch).total, a.Loss(batch).total);
  EXPECT_NE(fresh.Loss(batch).total, a.Loss(batch).total);
  // Not a resumed run: from the same parameters, the next step differs from the resumed run's,
  // whose optimiser state and step count (and so learning rate) carry on.
  Trainer resumed(TinyTraining(NetworkVariant::kStreaming));
  resumed.LoadCheckpoint(checkpoint);
  b.Step(batch);
  resumed.Step(batch);
  EXPECT_NE(b.Loss(batch).total, resumed.Loss(batch).total);

  EXPECT_THROW(b.LoadWeights(TempPath("missing.pt")), std::runtime_error);
  // A checkpoint is not a weights file.
  EXPECT_THROW(b.LoadWeights(checkpoint), std::runtime_error);
  TrainOptions other = TinyTraining(NetworkVariant::kStreaming);
  other.network.head_width = 12;
  Trainer c(other);
  EXPECT_THROW(c.LoadWeights(weights), std::runtime_error);
}

TEST(FilterNetworkTest, EvaluationComparesNoisyAndDenoisedFields) {
  const FieldDataset data = MakeDataset();
  Trainer trainer(TinyTraining(NetworkVariant::kStreaming));
  trainer.Step(data);
  const auto path = TempPath("eval.pt");
  trainer.SaveWeights(path);
  EvaluationOptions options;
  options.num_points = kEvalPoints;
  const EvaluationReport report = Evaluate(path, data, "synthetic", options);
  EXPECT_EQ(report.num_runs, 2);
  EXPECT_EQ(report.num_frames, 2 * kFrames);
  EXPECT_GT(report.noisy.precision, 0.0);
  EXPECT_GT(report.noisy.recall, 0.0);
  EXPECT_GT(report.noisy.d_error_mm, 0.0);
  EXPECT_GT(report.noisy.contact_iou_pct, 0.0);
  EXPECT_LT(report.noisy.contact_iou_pct, 100.0);
  EXPECT_GE(report.denoised.contact_iou_pct, 0.0);
  EXPECT_LE(report.denoised.contact_iou_pct, 100.0);
  EXPECT_NE(report.ToMarkdown().find("| denoised |"), std::string::npos);
  EXPECT_NE(report.ToMarkdown().find("contact IoU (%)"), std::string::npos);
}

TEST(FilterNetworkTest, ShippedWeightsLoadAndGiveFiniteOutputs) {
  const std::filesystem::path path =
      std::filesystem::path(TOCH_SOURCE_DIR) / "models" / "streaming" / "weights.pt";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no shipped weights at " << path;
  const FieldDataset data = MakeDataset();
  const Window w = FirstRun(data, kWindow);
  StreamingDenoiser stream(path);
  EXPECT_EQ(stream.network().variant, NetworkVariant::kStreaming);
  stream.SetObject(w.object);
  for (const FieldFrame& frame : w.frames) ExpectValid(stream.Step(frame), kEvalPoints);
}

TEST(FilterNetworkTest, TheShippedModelsEigenStepAgreesWithLibTorchs) {
  const std::filesystem::path path =
      std::filesystem::path(TOCH_SOURCE_DIR) / "models" / "streaming" / "weights.pt";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no shipped weights at " << path;
  const FieldDataset data = MakeDataset();
  const Window w = FirstRun(data, kWindow);
  DenoiserOptions reference;
  reference.backend = DenoiserBackend::kLibTorch;
  const auto weights = DenoiserWeights::Load(path);
  StreamingDenoiser eigen(weights), torch_step(weights, reference);
  eigen.SetObject(w.object);
  torch_step.SetObject(w.object);
  int queried = 0;
  for (std::size_t t = 0; t < w.frames.size(); ++t) {
    const DenoisedField a = eigen.Step(w.frames[t]);
    const DenoisedField b = torch_step.Step(w.frames[t]);
    ASSERT_EQ(a.queried, b.queried) << t;
    queried += static_cast<int>(a.queried.size());
    EXPECT_LE((a.c_prob - b.c_prob).cwiseAbs().maxCoeff(), kStepTolerance) << t;
    EXPECT_LE((a.d - b.d).cwiseAbs().maxCoeff(), kStepTolerance) << t;
    EXPECT_LE((a.y - b.y).cwiseAbs().maxCoeff(), kStepTolerance) << t;
  }
  EXPECT_GT(queried, 0);  // the comparison covered the decoder too
}

}  // namespace
}  // namespace toch::filter
