#include "toch/filter/refiner.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <random>

#include "test_hands.h"
#include "tiny_model.h"
#include "toch/core/metrics.h"
#include "toch/core/mirror.h"
#include "toch/core/primitives.h"
#include "toch/filter/latency.h"
#include "toch/filter/network_hand.h"

namespace toch::filter {
namespace {

constexpr std::int64_t kFrameNs = 33'333'333;  // 30 Hz
constexpr int kFrames = 8;
constexpr int kNumPoints = 500;
constexpr uint64_t kSeed = 9;
constexpr double kPi = 3.14159265358979323846;
constexpr double kMirrorTolerance = 1e-9;  // mirroring is exact up to the fit's arithmetic

/// An untrained model of each variant: the refiner's plumbing does not depend on the quality of
/// the weights.
std::filesystem::path TinyWeights(NetworkVariant variant) {
  return toch::testing::TinyWeights(::testing::TempDir(), "refiner_test", variant, kSeed);
}

/// How far a fit to the tracked hand's own field may leave that hand, mm: the smoothness term
/// pulls toward the previous frame of a hand that moves 1 mm a frame.
constexpr double kObservedFieldFitMm = 2.0;

/// A fit budget that never binds, seconds (the budget itself is tested in fitter_test.cc).
constexpr double kUnboundedFitBudgetS = 60.0;

struct Fixture {
  RayDevice device;
  ObjectLibrary objects{device};
  RefinerOptions options;

  Fixture() {
    objects.Add("sphere", MakeSphere(0.04f, 24, 48), kNumPoints, kSeed);
    objects.Add("box", MakeBox(Vec3f(0.03f, 0.03f, 0.03f)), kNumPoints, kSeed);
    options.streaming_weights = TinyWeights(NetworkVariant::kStreaming);
    // Outputs are compared frame for frame: no fit may end on the clock of a loaded host.
    options.fitter.time_budget_s = kUnboundedFitBudgetS;
  }
};

/// A hand moving a millimetre a frame, palm down, out of the field's reach of the sphere: the
/// plumbing of the refiner, with nothing in contact.
std::vector<StreamFrame> Sequence(const std::string& object, int frames, std::int64_t start_ns) {
  std::vector<StreamFrame> out;
  for (int t = 0; t < frames; ++t) {
    StreamFrame f;
    f.stream = "test";
    f.seq = static_cast<std::uint64_t>(t);
    f.t_ns = start_ns + t * kFrameNs;
    f.object_id = object;
    f.hand.trans = {0.09, 0.055 + 0.001 * t, 0.0};
    f.hand.pose[3 * 2 + 2] = 0.3;
    f.T_world_object.translation() = Eigen::Vector3d(0.1, 0.2, 0.3);
    f.T_world_object.linear() =
        Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    out.push_back(f);
  }
  return out;
}

/// `frames` with 1 cm of i.i.d. Gaussian jitter on the hand's translation, seeded by `kSeed`.
std::vector<StreamFrame> WithCentimetreJitter(std::vector<StreamFrame> frames) {
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> centimetre(0.0, 0.01);
  for (StreamFrame& f : frames) {
    for (double& x : f.hand.trans) x += centimetre(rng);
  }
  return frames;
}

/// A hand held still on the sphere, in the frame of the sphere as it moves and turns, tracked
/// with i.i.d. jitter of `sigma_m` on the translation; `lift_m` raises it off the sphere.
struct HeldSequence {
  std::vector<StreamFrame> clean, noisy;
};

HeldSequence Held(int frames, double sigma_m, double lift_m = 0.0) {
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> jitter(0.0, sigma_m);
  HeldSequence s;
  HandParams in_object = Sequence("sphere", 1, 0)[0].hand;
  in_object.trans[1] += lift_m;
  for (int t = 0; t < frames; ++t) {
    StreamFrame f = Sequence("sphere", 1, t * kFrameNs)[0];
    f.seq = static_cast<std::uint64_t>(t);
    f.T_world_object.translation() += Eigen::Vector3d(0.01 * t, 0.004 * t, 0.0);
    f.T_world_object.linear() =
        Eigen::AngleAxisd(0.02 * t, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
        f.T_world_object.linear();
    f.hand = HandModel::Default().Transformed(in_object, f.T_world_object);
    s.clean.push_back(f);
    for (int a = 0; a < 3; ++a) f.hand.trans[a] += jitter(rng);
    s.noisy.push_back(f);
  }
  return s;
}

/// `Sequence`'s hand sunk into the sphere, 2 cm from its centre plane and moving a millimetre a
/// frame: the fit pushes it out by centimetres.
std::vector<StreamFrame> SunkIntoTheSphere(int frames) {
  std::vector<StreamFrame> out = Sequence("sphere", frames, 0);
  for (StreamFrame& f : out) {
    HandParams in_object = f.hand;
    in_object.trans = {0.09, 0.02 + 0.001 * static_cast<double>(f.seq), 0.0};
    f.hand = HandModel::Default().Transformed(in_object, f.T_world_object);
  }
  return out;
}

/// The fit alone: no denoiser, no smoothing, no bound.
void FitAlone(RefinerOptions& options) {
  options.denoise = false;
  options.smooth = false;
  options.bound.enabled = false;
}

double KeypointMpjpeMm(const HandParams& a, const HandParams& b) {
  const HandModel& model = HandModel::Default();
  return MpjpeMm(model.Pose(a).keypoints, model.Pose(b).keypoints);
}

std::vector<RefinedFrame> RunAll(Refiner& refiner, const std::vector<StreamFrame>& frames) {
  std::vector<RefinedFrame> out;
  for (const StreamFrame& f : frames) {
    for (RefinedFrame& r : refiner.Push(f)) out.push_back(std::move(r));
  }
  for (RefinedFrame& r : refiner.Flush()) out.push_back(std::move(r));
  return out;
}

TEST(RefinerTest, OneFrameOutPerFrameInWithWarmupPassthrough) {
  Fixture fx;
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  const std::vector<RefinedFrame> out = RunAll(refiner, frames);
  ASSERT_EQ(out.size(), frames.size());
  for (int t = 0; t < kFrames; ++t) {
    EXPECT_EQ(out[t].seq, frames[t].seq);
    EXPECT_EQ(out[t].t_ns, frames[t].t_ns);
    if (t < fx.options.warmup_frames) {
      EXPECT_EQ(out[t].status, FrameStatus::kPassthrough) << t;
      EXPECT_EQ(out[t].hand.pose, frames[t].hand.pose);
      EXPECT_FALSE(out[t].fit_status.has_value()) << t;
      EXPECT_EQ(StatusLabel(out[t]), "passthrough");
    } else {
      EXPECT_NE(out[t].status, FrameStatus::kPassthrough) << t;
      EXPECT_GT(out[t].times.network_ns, 0);
    }
    EXPECT_GT(out[t].times.field_ns, 0);
    EXPECT_GE(out[t].times.total_ns, out[t].times.field_ns + out[t].times.network_ns);
  }
}

TEST(RefinerTest, RefinersSharingWeightsLoadedOnceAnswerAsRefinersLoadingTheirOwn) {
  Fixture fx;
  const RefinerModels models = RefinerModels::Load(fx.options);
  ASSERT_NE(models.streaming, nullptr);
  EXPECT_EQ(models.offline, nullptr);
  Refiner own(HandModel::Default(), fx.device, fx.objects, fx.options);
  Refiner first(HandModel::Default(), fx.device, fx.objects, fx.options, models);
  Refiner second(HandModel::Default(), fx.device, fx.objects, fx.options, models);
  const std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  const std::vector<RefinedFrame> expected = RunAll(own, frames);
  // Interleaved, as two streams on one worker: neither sees the other's state.
  std::vector<RefinedFrame> a, b;
  for (const StreamFrame& f : frames) {
    for (RefinedFrame& r : first.Push(f)) a.push_back(std::move(r));
    for (RefinedFrame& r : second.Push(f)) b.push_back(std::move(r));
  }
  ASSERT_EQ(a.size(), expected.size());
  ASSERT_EQ(b.size(), expected.size());
  for (std::size_t t = 0; t < expected.size(); ++t) {
    EXPECT_EQ(a[t].hand.pose, expected[t].hand.pose) << t;
    EXPECT_EQ(b[t].hand.pose, expected[t].hand.pose) << t;
    EXPECT_EQ(a[t].passthrough_reason,
              t < 2 ? PassthroughReason::kWarmup : PassthroughReason::kNone)
        << t;
  }
  EXPECT_THROW(Refiner(HandModel::Default(), fx.device, fx.objects, fx.options, RefinerModels{}),
               std::invalid_argument);
}

TEST(RefinerTest, AMeshRegisteredAgainUnderItsIdStartsANewWindow) {
  Fixture fx;
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  for (int t = 0; t < 4; ++t) refiner.Push(frames[t]);
  EXPECT_EQ(refiner.num_resets(), 0);
  fx.objects.Add("sphere", MakeSphere(0.05f, 24, 48), kNumPoints, kSeed);
  const std::vector<RefinedFrame> out = refiner.Push(frames[4]);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(refiner.num_resets(), 1);
  EXPECT_EQ(out[0].passthrough_reason, PassthroughReason::kWarmup);
}

TEST(RefinerTest, WithoutTheDenoiserTheFitTakesTheObservedField) {
  Fixture fx;
  fx.options.denoise = false;
  fx.options.streaming_weights = ::testing::TempDir() + "/no_such_weights.pt";
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  const std::vector<RefinedFrame> out = RunAll(refiner, frames);
  ASSERT_EQ(out.size(), frames.size());
  for (int t = fx.options.warmup_frames; t < kFrames; ++t) {
    EXPECT_NE(out[t].status, FrameStatus::kPassthrough) << t;
    EXPECT_TRUE(out[t].fit_status.has_value()) << t;
    EXPECT_EQ(out[t].times.network_ns, 0) << t;
  }
  // Unsmoothed, the observed field is the tracked hand's own: the fit keeps that hand.
  fx.options.smooth = false;
  Refiner exact(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> kept = RunAll(exact, frames);
  const HandModel& model = HandModel::Default();
  for (int t = fx.options.warmup_frames; t < kFrames; ++t) {
    ASSERT_EQ(kept[t].status, FrameStatus::kRefined) << t;
    EXPECT_LT(MpjpeMm(model.Pose(kept[t].hand).keypoints, model.Pose(frames[t].hand).keypoints),
              kObservedFieldFitMm)
        << t;
  }

  RefinerOptions lookahead = fx.options;
  lookahead.lookahead = 2;
  lookahead.offline_weights = fx.options.streaming_weights;
  const Status s = lookahead.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("denoise"), std::string::npos) << s.message();
}

TEST(RefinerTest, TheStreamsOwnNoiseDecidesTheDenoisersShare) {
  Fixture fx;
  const std::vector<StreamFrame> clean = Held(kFrames, 0.0).clean;
  const std::vector<StreamFrame> noisy = Held(kFrames, 0.01).noisy;

  Refiner fused(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> fused_clean = RunAll(fused, clean);
  RefinerOptions observed_only = fx.options;
  observed_only.denoise = false;
  Refiner fit_only(HandModel::Default(), fx.device, fx.objects, observed_only);
  const std::vector<RefinedFrame> fit_only_clean = RunAll(fit_only, clean);
  ASSERT_EQ(fused_clean.size(), clean.size());
  ASSERT_EQ(fit_only_clean.size(), clean.size());
  // A jitter-free stream: the denoiser's (untrained) field gets no share, and the fit is the one
  // of the observed field alone.
  for (int t = fx.options.warmup_frames; t < kFrames; ++t) {
    ASSERT_EQ(fused_clean[t].status, FrameStatus::kRefined) << t;
    EXPECT_LT(fused_clean[t].network_share, 1e-9) << t;
    EXPECT_EQ(fit_only_clean[t].network_share, 0.0) << t;
    for (int i = 0; i < kNumPose; ++i) {
      EXPECT_NEAR(fused_clean[t].hand.pose[i], fit_only_clean[t].hand.pose[i], 1e-6) << t;
    }
  }

  Refiner fused_noisy(HandModel::Default(), fx.device, fx.objects, fx.options);
  RefinerOptions unfused = fx.options;
  unfused.fusion.enabled = false;
  Refiner network_only(HandModel::Default(), fx.device, fx.objects, unfused);
  const std::vector<RefinedFrame> shares = RunAll(fused_noisy, noisy);
  const std::vector<RefinedFrame> whole = RunAll(network_only, noisy);
  ASSERT_EQ(shares.size(), noisy.size());
  for (int t = fx.options.warmup_frames; t < kFrames; ++t) {
    // 1 cm of jitter against the denoiser's 4 mm: most of the field is the network's.
    EXPECT_GT(shares[t].network_share, 0.5) << t;
    EXPECT_LT(shares[t].network_share, 1.0) << t;
    EXPECT_EQ(whole[t].network_share, 1.0) << t;
  }
}

/// A hand away from the object, its own field without a correspondence within the fit's gate,
/// gives the denoiser no share however much it jitters: the denoiser's contact is a grasp that
/// the hand has left or not yet reached. The same hand near the object gives it most of the field.
TEST(RefinerTest, AHandAwayFromTheObjectGivesTheDenoiserNoShare) {
  Fixture fx;
  fx.options.gate.enabled = false;
  fx.options.fitter.correspondence_gate_m = 0.02;
  const std::vector<StreamFrame> near = Held(kFrames, 0.01).noisy;
  const std::vector<StreamFrame> away = Held(kFrames, 0.01, 0.08).noisy;
  Refiner on_near(HandModel::Default(), fx.device, fx.objects, fx.options);
  Refiner on_away(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> a = RunAll(on_near, near);
  const std::vector<RefinedFrame> b = RunAll(on_away, away);
  ASSERT_EQ(a.size(), near.size());
  ASSERT_EQ(b.size(), away.size());
  for (int t = fx.options.warmup_frames; t < kFrames; ++t) {
    ASSERT_EQ(b[t].status, FrameStatus::kRefined) << t;
    EXPECT_GT(a[t].network_share, 0.5) << t;
    EXPECT_EQ(b[t].network_share, 0.0) << t;
  }
}

/// The fit's correspondence gate grows with the stream's own noise: the floor on a clean stream,
/// wider on a jittering one, the fitter's fixed gate with the gate's adaptation off; no gate on
/// the warm-up frames, which are not fitted.
TEST(RefinerTest, TheCorrespondenceGateFollowsTheStreamsNoise) {
  Fixture fx;
  fx.options.gate.enabled = true;
  fx.options.gate.floor_m = 0.01;
  fx.options.gate.noise_multiple = 1.0;
  fx.options.fitter.correspondence_gate_m = 0.025;
  const std::vector<StreamFrame> clean = Sequence("sphere", kFrames, 0);
  const std::vector<StreamFrame> noisy = WithCentimetreJitter(clean);
  Refiner on_clean(HandModel::Default(), fx.device, fx.objects, fx.options);
  Refiner on_noisy(HandModel::Default(), fx.device, fx.objects, fx.options);
  RefinerOptions fixed = fx.options;
  fixed.gate.enabled = false;
  Refiner with_fixed(HandModel::Default(), fx.device, fx.objects, fixed);
  const std::vector<RefinedFrame> a = RunAll(on_clean, clean);
  const std::vector<RefinedFrame> b = RunAll(on_noisy, noisy);
  const std::vector<RefinedFrame> c = RunAll(with_fixed, noisy);
  ASSERT_EQ(b.size(), noisy.size());
  for (int t = 0; t < fx.options.warmup_frames; ++t) EXPECT_EQ(b[t].correspondence_gate_m, 0.0);
  for (int t = fx.options.warmup_frames; t < kFrames; ++t) {
    ASSERT_EQ(b[t].status, FrameStatus::kRefined) << t;
    EXPECT_EQ(c[t].correspondence_gate_m, 0.025) << t;
    EXPECT_NEAR(a[t].correspondence_gate_m, 0.01, 5e-4) << t;
    // 1 cm of translation jitter: about 1 cm more gate.
    EXPECT_GT(b[t].correspondence_gate_m, 0.015) << t;
    EXPECT_LT(b[t].correspondence_gate_m, 0.03) << t;
  }
}

/// A hand sunk into the sphere: the fit pushes it out by more than the bound allows a
/// stream without noise, and the bound holds every refined frame within the allowed correction
/// of the tracked hand, and says so.
TEST(RefinerTest, TheBoundScalesACorrectionLargerThanTheNoiseAllowsBackTowardTheTrackedHand) {
  Fixture fx;
  FitAlone(fx.options);
  const std::vector<StreamFrame> frames = SunkIntoTheSphere(3 * kFrames);
  const HandModel& model = HandModel::Default();
  const auto correction_mm = [](const RefinedFrame& r, const StreamFrame& f) {
    return KeypointMpjpeMm(r.hand, f.hand);
  };
  Refiner unbounded(model, fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> free = RunAll(unbounded, frames);
  double largest_mm = 0.0;
  for (size_t t = 0; t < frames.size(); ++t) {
    EXPECT_EQ(free[t].correction_scale, 1.0);
    if (free[t].status == FrameStatus::kRefined) {
      largest_mm = std::max(largest_mm, correction_mm(free[t], frames[t]));
    }
  }
  constexpr double kFloorMm = 1.0;
  ASSERT_GT(largest_mm, 3.0 * kFloorMm) << "the fit must move the hand for this test to bite";

  fx.options.bound.enabled = true;
  fx.options.bound.floor_m = 1e-3 * kFloorMm;
  fx.options.bound.noise_multiple = 0.0;  // The hovering hand has no jitter anyway.
  Refiner bounded(model, fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> out = RunAll(bounded, frames);
  ASSERT_EQ(out.size(), frames.size());
  int scaled = 0;
  for (size_t t = 0; t < frames.size(); ++t) {
    if (out[t].status != FrameStatus::kRefined) continue;
    // The blend is linear in the parameters, the keypoints nearly so.
    EXPECT_LT(correction_mm(out[t], frames[t]), 1.05 * kFloorMm) << "frame " << t;
    EXPECT_GT(out[t].correction_scale, 0.0);
    EXPECT_LE(out[t].correction_scale, 1.0);
    if (out[t].correction_scale < 1.0) ++scaled;
  }
  EXPECT_GT(scaled, 0);
}

TEST(DenoisedFieldTest, FromFieldIsTheFieldItself) {
  TochField field;
  field.c = {1, 0, 1};
  field.d.resize(3);
  field.d << 0.001f, 0.0f, -0.002f;
  field.y = Points3f::Zero(3, 3);
  field.y.row(0) << 0.01f, 0.02f, 0.03f;
  field.y.row(2) << -0.01f, 0.0f, 0.05f;
  const DenoisedField denoised = DenoisedField::FromField(field);
  EXPECT_EQ(denoised.c_prob(0), 1.0f);
  EXPECT_EQ(denoised.c_prob(1), 0.0f);
  EXPECT_EQ(denoised.queried, (std::vector<int>{0, 1, 2}));
  const TochField back = denoised.ToField(0.5f);
  EXPECT_EQ(back.c, field.c);
  EXPECT_EQ(back.d, field.d);
  EXPECT_EQ(back.y, field.y);
}

TEST(RefinerTest, ResetsOnAGapAnObjectChangeAndASideChange) {
  Fixture fx;
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  RunAll(refiner, Sequence("sphere", 4, 0));
  EXPECT_EQ(refiner.num_resets(), 0);
  EXPECT_EQ(refiner.frames_in_window(), 4);

  // A gap longer than max_gap_ns.
  std::vector<RefinedFrame> out =
      RunAll(refiner, Sequence("sphere", 3, 4 * kFrameNs + fx.options.max_gap_ns));
  EXPECT_EQ(refiner.num_resets(), 1);
  EXPECT_EQ(out.front().status, FrameStatus::kPassthrough);
  EXPECT_EQ(refiner.frames_in_window(), 3);

  // Another object, right after.
  out =
      RunAll(refiner,
             Sequence("box", 2, refiner.frames_in_window() * kFrameNs + 2 * fx.options.max_gap_ns));
  EXPECT_EQ(refiner.num_resets(), 2);
  std::vector<StreamFrame> box = Sequence("box", 2, 100 * kFrameNs + 10 * fx.options.max_gap_ns);
  RunAll(refiner, box);
  const int before = refiner.num_resets();
  // The same object and time base, but a left hand: a reset too.
  std::vector<StreamFrame> left = Sequence("box", 1, box.back().t_ns + kFrameNs);
  left[0].hand.side = Side::kLeft;
  RunAll(refiner, left);
  EXPECT_EQ(refiner.num_resets(), before + 1);
  // An object that is not registered: passed through, which ends the window (a reset).
  const std::vector<RefinedFrame> unknown =
      refiner.Push(Sequence("nonexistent", 1, box.back().t_ns + 2 * kFrameNs)[0]);
  ASSERT_EQ(unknown.size(), 1u);
  EXPECT_EQ(unknown[0].status, FrameStatus::kPassthrough);
  EXPECT_EQ(refiner.num_resets(), before + 2);
}

TEST(RefinerTest, AFitThatDivergesFallsBackToTheTrackersFrame) {
  Fixture fx;
  fx.options.fitter.max_deviation_m = 1e-12;  // Any fit "diverges" from the tracker.
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  const std::vector<RefinedFrame> out = RunAll(refiner, frames);
  for (int t = fx.options.warmup_frames; t < kFrames; ++t) {
    ASSERT_EQ(out[t].status, FrameStatus::kDegraded) << t;
    ASSERT_EQ(out[t].fit_status, FitStatus::kDiverged) << t;
    EXPECT_EQ(StatusLabel(out[t]), "degraded (diverged)");
    for (int i = 0; i < kNumPose; ++i)
      EXPECT_NEAR(out[t].hand.pose[i], frames[t].hand.pose[i], 1e-9);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(out[t].hand.trans[i], frames[t].hand.trans[i], 1e-9);
  }
}

/// A fit cut short by its work budget sends the solver's best point, not the tracker's frame,
/// and the next frame's fit goes on from it: its hands lie closer to the converged fits' than the
/// tracker's frames do.
TEST(RefinerTest, AFitThatRunsOutOfBudgetSendsItsBestPoint) {
  Fixture fx;
  FitAlone(fx.options);
  const std::vector<StreamFrame> frames = SunkIntoTheSphere(3 * kFrames);
  const HandModel& model = HandModel::Default();
  Refiner unbounded(model, fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> converged = RunAll(unbounded, frames);
  // About four of the solver's evaluations of these fits (300 rows each), where the converged
  // fits take 2-19.
  fx.options.fitter.work_budget_rows = 1200;
  Refiner cut_short(model, fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> cut = RunAll(cut_short, frames);
  ASSERT_EQ(cut.size(), frames.size());
  double tracker_mm = 0.0, cut_mm = 0.0;
  int fitted = 0;
  for (size_t t = 0; t < frames.size(); ++t) {
    if (!converged[t].fit_status) continue;
    ASSERT_EQ(converged[t].status, FrameStatus::kRefined) << t;
    ASSERT_EQ(cut[t].fit_status, FitStatus::kBudgetExhausted) << t;
    EXPECT_EQ(StatusLabel(cut[t]), "degraded (budget_exhausted)");
    EXPECT_FALSE(cut[t].fit_cpu_time_ran_out);
    EXPECT_GE(cut[t].fit_iterations, 1) << t;
    EXPECT_GT(KeypointMpjpeMm(cut[t].hand, frames[t].hand), 0.1)
        << "frame " << t << " is the tracker's";
    tracker_mm += KeypointMpjpeMm(frames[t].hand, converged[t].hand);
    cut_mm += KeypointMpjpeMm(cut[t].hand, converged[t].hand);
    ++fitted;
  }
  ASSERT_GT(fitted, 0);
  ASSERT_GT(tracker_mm / fitted, 3.0) << "the fit must move the hand for this test to bite";
  EXPECT_LT(cut_mm, 0.75 * tracker_mm);
}

TEST(RefinerTest, AMirroredSequenceGivesMirroredOutput) {
  Fixture fx;
  Mesh mirrored_sphere = MakeSphere(0.04f, 24, 48);
  mirrored_sphere.vertices.col(0) = -mirrored_sphere.vertices.col(0);
  mirrored_sphere.faces.col(1).swap(mirrored_sphere.faces.col(2));
  fx.objects.Add("mirrored_sphere", mirrored_sphere, kNumPoints, kSeed);

  Refiner right(HandModel::Default(), fx.device, fx.objects, fx.options);
  Refiner left(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  std::vector<StreamFrame> mirrored = frames;
  const Eigen::Matrix3d M = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  for (StreamFrame& f : mirrored) {
    f.hand = Mirrored(f.hand);
    f.object_id = "mirrored_sphere";
    f.T_world_object.linear() = M * f.T_world_object.linear() * M;
    f.T_world_object.translation() = M * f.T_world_object.translation();
  }
  const std::vector<RefinedFrame> a = RunAll(right, frames);
  const std::vector<RefinedFrame> b = RunAll(left, mirrored);
  ASSERT_EQ(a.size(), b.size());
  for (size_t t = 0; t < a.size(); ++t) {
    EXPECT_EQ(a[t].status, b[t].status);
    EXPECT_EQ(a[t].contact_points, b[t].contact_points);
    const HandParams back = Mirrored(b[t].hand);
    EXPECT_EQ(back.side, Side::kRight);
    for (int i = 0; i < kNumPose; ++i)
      EXPECT_NEAR(back.pose[i], a[t].hand.pose[i], kMirrorTolerance);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(back.trans[i], a[t].hand.trans[i], kMirrorTolerance);
  }
}

TEST(RefinerTest, LookaheadDelaysEachFrameByLAndFlushReleasesTheRest) {
  Fixture fx;
  fx.options.lookahead = 3;
  fx.options.offline_weights = TinyWeights(NetworkVariant::kOffline);
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  std::vector<RefinedFrame> out;
  for (int t = 0; t < kFrames; ++t) {
    const std::vector<RefinedFrame> ready = refiner.Push(frames[t]);
    ASSERT_EQ(ready.size(), t < fx.options.lookahead ? 0u : 1u) << t;
    if (!ready.empty()) {
      EXPECT_EQ(ready[0].seq, frames[t - fx.options.lookahead].seq);
    }
    out.insert(out.end(), ready.begin(), ready.end());
  }
  const std::vector<RefinedFrame> rest = refiner.Flush();
  EXPECT_EQ(rest.size(), static_cast<size_t>(fx.options.lookahead));
  out.insert(out.end(), rest.begin(), rest.end());
  ASSERT_EQ(out.size(), frames.size());
  for (int t = 0; t < kFrames; ++t) EXPECT_EQ(out[t].seq, frames[t].seq);
}

TEST(RefinerTest, SmoothingInTheObjectsFrameRemovesJitterWithoutLaggingTheObject) {
  constexpr int kHeldFrames = 40;
  constexpr int kSettle = 10;  // Frames before the filter's output is scored.
  const HeldSequence held = Held(kHeldFrames, 0.005);
  const HandModel& model = HandModel::Default();
  const auto error_mm = [&](bool smooth) {
    Fixture fx;
    // No correspondence, no penetration term and priors that dominate: the fit returns what went
    // into it, so this measures the smoothing stage alone.
    fx.options.fitter.contact_threshold = 1.0;
    fx.options.fitter.penetration_weight = 0.0;
    fx.options.fitter.prior_pose_weight = 1e6;
    fx.options.fitter.prior_trans_weight = 1e6;
    fx.options.smooth = smooth;
    fx.options.smoothing.min_cutoff_hz = 1.0;
    Refiner refiner(model, fx.device, fx.objects, fx.options);
    const std::vector<RefinedFrame> out = RunAll(refiner, held.noisy);
    EXPECT_EQ(out.size(), held.noisy.size());
    double sum = 0.0;
    for (int t = kSettle; t < kHeldFrames; ++t) {
      EXPECT_EQ(out[t].status, FrameStatus::kRefined) << t;
      sum += MpjpeMm(model.Pose(out[t].hand).keypoints, model.Pose(held.clean[t].hand).keypoints);
    }
    return sum / (kHeldFrames - kSettle);
  };
  double raw = 0.0;
  for (int t = kSettle; t < kHeldFrames; ++t) {
    raw +=
        MpjpeMm(model.Pose(held.noisy[t].hand).keypoints, model.Pose(held.clean[t].hand).keypoints);
  }
  raw /= kHeldFrames - kSettle;
  const double unsmoothed = error_mm(false);
  const double smoothed = error_mm(true);
  // The object moves 1 cm and turns 1 degree a frame; in its frame the hand stands still, so the
  // filter removes most of the jitter and adds no lag.
  EXPECT_LT(smoothed, 0.5 * raw) << "raw " << raw << " mm, unsmoothed " << unsmoothed << " mm";
  EXPECT_LT(smoothed, unsmoothed);
}

TEST(RefinerTest, InContactTheSmoothingsCutOffsAreScaled) {
  // Every frame in contact (any point counts: threshold 0, distance 1 m): a 2 Hz filter scaled
  // by 0.5 is the 1 Hz filter, frame for frame. Never in contact (threshold 1 and distance 0, which
  // no sigmoid passes), the scale does nothing.
  const HeldSequence held = Held(12, 0.005);
  const auto run = [&](double cutoff_hz, double scale, bool contact, bool near = true) {
    Fixture fx;
    fx.options.fitter.contact_threshold = 1.0;
    fx.options.fitter.penetration_weight = 0.0;
    fx.options.smoothing.min_cutoff_hz = cutoff_hz;
    fx.options.contact_cutoff_scale = scale;
    fx.options.contact_threshold = contact ? 0.0 : 1.0;
    fx.options.contact_distance_m = contact ? 1.0 : 0.0;
    // Not near: a gate of a nanometre, which no correspondence of the tracked hand's field
    // passes (to float precision).
    fx.options.gate.enabled = false;
    if (!near) fx.options.fitter.correspondence_gate_m = 1e-9;
    Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
    return RunAll(refiner, held.noisy);
  };
  const auto expect_same = [](const std::vector<RefinedFrame>& a,
                              const std::vector<RefinedFrame>& b, bool same) {
    ASSERT_EQ(a.size(), b.size());
    bool all_same = true;
    for (size_t t = 0; t < a.size(); ++t) {
      all_same = all_same && a[t].hand.pose == b[t].hand.pose && a[t].hand.trans == b[t].hand.trans;
    }
    EXPECT_EQ(all_same, same);
  };
  const std::vector<RefinedFrame> scaled = run(2.0, 0.5, true);
  for (size_t t = 0; t < scaled.size(); ++t) EXPECT_GT(scaled[t].contact_points, 0) << t;
  expect_same(scaled, run(1.0, 1.0, true), true);
  expect_same(scaled, run(2.0, 1.0, true), false);
  const std::vector<RefinedFrame> apart = run(2.0, 0.5, false);
  for (size_t t = 0; t < apart.size(); ++t) EXPECT_EQ(apart[t].contact_points, 0) << t;
  expect_same(apart, run(2.0, 1.0, false), true);
  // The denoised field in contact, but the tracked hand not near the object: the filter takes
  // the hand as leaving and keeps its own cut-offs.
  expect_same(run(2.0, 0.5, true, false), run(2.0, 1.0, true, false), true);
}

TEST(RefinerTest, FramesWithoutAKnownObjectPassThroughSmoothedAndTheWindowRestarts) {
  Fixture fx;
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  std::vector<StreamFrame> frames = Sequence("sphere", 3 * kFrames, 0);
  for (int t = kFrames; t < 2 * kFrames; ++t) frames[t].object_id = t % 2 ? "" : "unknown";
  std::vector<RefinedFrame> out;
  for (const StreamFrame& f : frames) {
    const std::vector<RefinedFrame> ready = refiner.Push(f);
    ASSERT_EQ(ready.size(), 1u) << "seq " << f.seq;  // Answered at once, whatever the object.
    out.push_back(ready.front());
  }
  HandOneEuroFilter smoother(fx.options.free_hand_smoothing);
  for (int t = kFrames; t < 2 * kFrames; ++t) {
    EXPECT_EQ(out[t].status, FrameStatus::kPassthrough) << t;
    EXPECT_EQ(out[t].contact_points, 0);
    // Smoothed in the world frame by the free hand's filter, from the first frame without an
    // object on.
    const HandParams expected = smoother.Filter(frames[t].hand, frames[t].t_ns);
    for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(out[t].hand.trans[i], expected.trans[i]) << t;
    EXPECT_EQ(out[t].hand.pose, expected.pose);
  }
  // The motion is kept: the smoothed hand follows the tracker, a little behind it.
  EXPECT_GT(out[2 * kFrames - 1].hand.trans[1], out[kFrames].hand.trans[1]);
  EXPECT_LT(out[2 * kFrames - 1].hand.trans[1], frames[2 * kFrames - 1].hand.trans[1]);
  // Back on the object, the window starts again with its warm-up.
  for (int t = 2 * kFrames; t < 2 * kFrames + fx.options.warmup_frames; ++t) {
    EXPECT_EQ(out[t].status, FrameStatus::kPassthrough) << t;
  }
  EXPECT_NE(out[3 * kFrames - 1].status, FrameStatus::kPassthrough);
  EXPECT_EQ(refiner.num_resets(), 1);
}

TEST(RefinerTest, PassThroughWithoutSmoothingIsTheTrackersHand) {
  Fixture fx;
  fx.options.smooth = false;
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  for (StreamFrame f : Sequence("", kFrames, 0)) {
    const std::vector<RefinedFrame> out = refiner.Push(f);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_EQ(out[0].status, FrameStatus::kPassthrough);
    EXPECT_EQ(out[0].hand.pose, f.hand.pose);
    EXPECT_EQ(out[0].hand.trans, f.hand.trans);
  }
}

// ---------------------------------------------------------------------------------------------
// Hands given as keypoints or vertices (hand_observation_fitter.h).

/// RMS over frames and keypoints of the second difference `x_{t+1} − 2 x_t + x_{t−1}`, mm: a
/// stream's jitter (constant velocity has none).
double SecondDifferenceRmsMm(const std::vector<Keypoints>& frames) {
  double squared = 0.0;
  int n = 0;
  for (std::size_t t = 1; t + 1 < frames.size(); ++t) {
    squared += (frames[t + 1] - 2.0 * frames[t] + frames[t - 1]).rowwise().squaredNorm().sum();
    n += kNumKeypoints;
  }
  return 1e3 * std::sqrt(squared / n);
}

/// Mean keypoint distance between two streams over frames `[from, end)`, mm.
double MeanDistanceMm(const std::vector<Keypoints>& a, const std::vector<Keypoints>& b,
                      std::size_t from) {
  double sum = 0.0;
  for (std::size_t t = from; t < a.size(); ++t) sum += MpjpeMm(a[t], b[t]);
  return sum / static_cast<double>(a.size() - from);
}

/// Frame `t` of a keypoint stream "free": the default hand, fingers a little bent, at
/// (`x`, 0.3, 0) in the world, its keypoints with i.i.d. noise from `noise` and `rng`; the clean
/// keypoints go to `truth`.
StreamFrame NoisyKeypointFrame(int t, double x, const std::string& object_id,
                               std::normal_distribution<double>& noise, std::mt19937_64& rng,
                               std::vector<Keypoints>& truth) {
  HandParams hand;
  hand.pose[3 * 2 + 2] = 0.3;
  hand.trans = {x, 0.3, 0.0};
  truth.push_back(HandModel::Default().Pose(hand).keypoints);
  HandObservation seen;
  seen.keypoints = truth.back();
  for (int i = 0; i < seen.keypoints.size(); ++i) seen.keypoints.data()[i] += noise(rng);
  StreamFrame frame;
  frame.stream = "free";
  frame.seq = static_cast<std::uint64_t>(t);
  frame.t_ns = t * kFrameNs;
  frame.object_id = object_id;
  frame.observation = seen;
  return frame;
}

TEST(RefinerObservedHandsTest, AFreeHandFarFromTheObjectKeepsItsMotionWithLessJitter) {
  constexpr int kFreeFrames = 40;
  constexpr double kNoiseM = 0.0015;
  // The hand drifts 1 cm over the 40 frames (7.5 mm/s); the answer must follow (checked last).
  constexpr double kDriftM = 0.01;
  Fixture fx;
  // The fit takes the observed field: an untrained network's field would invent contacts.
  fx.options.denoise = false;
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> noise(0.0, kNoiseM);
  std::vector<Keypoints> truth, sent, answered;
  std::vector<FrameStatus> statuses;
  for (int t = 0; t < kFreeFrames; ++t) {
    // 30 cm from the box, drifting.
    const StreamFrame frame =
        NoisyKeypointFrame(t, 0.4 + kDriftM * t / kFreeFrames, "box", noise, rng, truth);
    const std::vector<RefinedFrame> out = refiner.Push(frame);
    ASSERT_EQ(out.size(), 1u);
    ASSERT_TRUE(out[0].keypoints.has_value());
    EXPECT_FALSE(out[0].vertices.has_value());
    EXPECT_EQ(out[0].contact_points, 0) << t;
    statuses.push_back(out[0].status);
    sent.push_back(frame.observation->keypoints);
    answered.push_back(*out[0].keypoints);
  }
  EXPECT_EQ(statuses.back(), FrameStatus::kRefined);
  constexpr std::size_t kSettled = 5;
  const double input_error = MeanDistanceMm(sent, truth, kSettled);
  const double output_to_input = MeanDistanceMm(answered, sent, kSettled);
  const double output_error = MeanDistanceMm(answered, truth, kSettled);
  const double input_jitter = SecondDifferenceRmsMm(sent);
  const double output_jitter = SecondDifferenceRmsMm(answered);
  RecordProperty("input_error_mm", std::to_string(input_error));
  RecordProperty("output_error_mm", std::to_string(output_error));
  RecordProperty("input_jitter_mm", std::to_string(input_jitter));
  RecordProperty("output_jitter_mm", std::to_string(output_jitter));
  std::cout << "free hand: input " << input_error << " mm from the truth, output " << output_error
            << " mm, output to input " << output_to_input << " mm; jitter " << input_jitter
            << " mm in, " << output_jitter << " mm out\n";
  EXPECT_LT(output_to_input, 5.0);
  EXPECT_LT(output_error, input_error);
  EXPECT_LT(output_jitter, 0.5 * input_jitter);
  // The motion is kept: from the settled frames to the last, the answer moves as the hand does.
  const Eigen::RowVector3d moved = (answered.back() - answered[kSettled]).colwise().mean();
  const Eigen::RowVector3d truly_moved = (truth.back() - truth[kSettled]).colwise().mean();
  EXPECT_LT(1e3 * (moved - truly_moved).norm(), 2.0);
}

/// The shift in frames (within ±`max_shift`) at which the answered wrist's velocity best matches
/// the true wrist's (the cross-correlation's peak): 0 for no lag, k > 0 when the answer trails by
/// k frames.
int LagFrames(const std::vector<Keypoints>& truth, const std::vector<Keypoints>& answered,
              int max_shift) {
  int best = 0;
  double best_score = -std::numeric_limits<double>::infinity();
  for (int k = -max_shift; k <= max_shift; ++k) {
    double score = 0.0;
    for (int t = 1 + max_shift; t + max_shift < static_cast<int>(truth.size()); ++t) {
      const Eigen::RowVector3d v_true = truth[t].row(0) - truth[t - 1].row(0);
      const Eigen::RowVector3d v_out = answered[t + k].row(0) - answered[t + k - 1].row(0);
      score += v_true.dot(v_out);
    }
    if (score > best_score) {
      best_score = score;
      best = k;
    }
  }
  return best;
}

TEST(RefinerObservedHandsTest, AFreeHandWithNoObjectIsNotLaggedWhenItMoves) {
  constexpr int kFrames = 90;
  constexpr double kNoiseM = 0.0015;
  // A swing of ±5 cm at 0.5 Hz: up to 16 cm/s, as a hand moves in the air.
  constexpr double kAmplitudeM = 0.05;
  constexpr double kSwingHz = 0.5;
  const auto run = [&](const OneEuroOptions& free_hand, std::vector<Keypoints>& truth,
                       std::vector<Keypoints>& sent, std::vector<Keypoints>& answered) {
    Fixture fx;
    fx.options.denoise = false;
    fx.options.free_hand_smoothing = free_hand;
    Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
    std::mt19937_64 rng(kSeed);
    std::normal_distribution<double> noise(0.0, kNoiseM);
    for (int t = 0; t < kFrames; ++t) {
      const double s = static_cast<double>(t) * kFrameNs * 1e-9;
      const double x = 0.4 + kAmplitudeM * std::sin(2.0 * kPi * kSwingHz * s);
      const StreamFrame frame = NoisyKeypointFrame(t, x, "", noise, rng, truth);
      const std::vector<RefinedFrame> out = refiner.Push(frame);
      ASSERT_EQ(out.size(), 1u);
      ASSERT_EQ(out[0].status, FrameStatus::kPassthrough);
      ASSERT_TRUE(out[0].keypoints.has_value());
      sent.push_back(frame.observation->keypoints);
      answered.push_back(*out[0].keypoints);
    }
  };
  std::vector<Keypoints> truth, sent, answered;
  run(RefinerOptions{}.free_hand_smoothing, truth, sent, answered);
  constexpr std::size_t kSettled = 10;
  const double output_to_input = MeanDistanceMm(answered, sent, kSettled);
  const int lag = LagFrames(truth, answered, 5);
  const double input_jitter = SecondDifferenceRmsMm(sent);
  const double output_jitter = SecondDifferenceRmsMm(answered);
  std::cout << "free hand, no object, swinging: output to input " << output_to_input << " mm, lag "
            << lag << " frames; jitter " << input_jitter << " mm in, " << output_jitter
            << " mm out\n";
  EXPECT_EQ(lag, 0);
  EXPECT_LT(output_to_input, 4.0);
  EXPECT_LT(output_jitter, input_jitter);
  // A fixed 1 Hz filter with beta 1 on the same stream trails the hand: the check above can fail.
  std::vector<Keypoints> truth_slow, sent_slow, answered_slow;
  run(OneEuroOptions{1.0, 1.0, 1.0, 0.0, std::nullopt}, truth_slow, sent_slow, answered_slow);
  EXPECT_GE(LagFrames(truth_slow, answered_slow, 5), 2);
  EXPECT_GT(MeanDistanceMm(answered_slow, sent_slow, kSettled), output_to_input + 2.0);
}

TEST(RefinerObservedHandsTest, VerticesAreFittedAndAnsweredAndAResetRestartsTheFit) {
  Fixture fx;
  Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
  HandParams hand;
  hand.pose[3 * 5 + 2] = 0.4;
  hand.betas[0] = 0.5;
  hand.trans = {0.1, -0.2, 0.5};
  const PosedHand posed = HandModel::Default().Pose(hand);
  StreamFrame frame;
  frame.stream = "dense";
  HandObservation seen;
  seen.kind = HandObservation::Kind::kVertices;
  seen.vertices = posed.vertices;
  seen.shape_given = true;
  frame.hand.betas = hand.betas;
  frame.observation = seen;
  for (std::int64_t t_ns : {std::int64_t{0}, kFrameNs, std::int64_t{0} /* back in time */}) {
    frame.t_ns = t_ns;
    const std::vector<RefinedFrame> out = refiner.Push(frame);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_EQ(out[0].status, FrameStatus::kPassthrough);  // no object
    ASSERT_TRUE(out[0].vertices.has_value());
    EXPECT_FALSE(out[0].keypoints.has_value());
    EXPECT_EQ(out[0].hand.betas, hand.betas);  // given, held
    EXPECT_LT(MpvpeMm(*out[0].vertices, posed.vertices), 2.0);
    EXPECT_GT(out[0].times.observation_ns, 0);
  }
  // A hand of parameters that asks for its vertices gets those of the hand that goes out.
  StreamFrame parameters;
  parameters.stream = "dense";
  parameters.t_ns = 5 * kFrameNs;
  parameters.hand = hand;
  parameters.return_vertices = true;
  fx.options.smooth = false;
  Refiner exact(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> out = exact.Push(parameters);
  ASSERT_EQ(out.size(), 1u);
  ASSERT_TRUE(out[0].vertices.has_value());
  EXPECT_FALSE(out[0].keypoints.has_value());
  EXPECT_EQ(out[0].times.observation_ns, 0);
  EXPECT_EQ(*out[0].vertices, posed.vertices);
}

TEST(RefinerObservedHandsTest, AStreamThatResetsEstimatesItsShapeAgain) {
  // Twelve frames of one hand, then twelve of a hand with another shape. The shape is estimated
  // over a stream's first 10 frames and then held, so it stays the first hand's while the
  // stream goes on, and becomes the second's when the stream resets (time going backwards).
  constexpr int kFramesPerHand = 12;
  constexpr double kSecondShape = 2.0;
  const auto shape_after_switch = [](bool reset) {
    Fixture fx;
    Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
    double beta = 0.0;
    for (int t = 0; t < 2 * kFramesPerHand; ++t) {
      HandParams hand;
      hand.pose[3 * 5 + 2] = 0.4;
      hand.trans = {0.0, 0.0, 0.5};
      const bool second = t >= kFramesPerHand;
      if (second) hand.betas[0] = kSecondShape;
      StreamFrame frame;
      frame.stream = "shape";
      frame.seq = static_cast<std::uint64_t>(t);
      frame.t_ns = (second && reset ? t - kFramesPerHand : t) * kFrameNs;
      HandObservation seen;
      seen.keypoints = HandModel::Default().Pose(hand).keypoints;
      frame.observation = seen;
      const std::vector<RefinedFrame> out = refiner.Push(frame);
      EXPECT_EQ(out.size(), 1u);
      if (!out.empty()) beta = out[0].hand.betas[0];
    }
    return beta;
  };
  EXPECT_LT(std::abs(shape_after_switch(/*reset=*/false)), 0.2);
  EXPECT_LT(std::abs(shape_after_switch(/*reset=*/true) - kSecondShape), 0.5);
}

TEST(ObjectLibraryTest, RepairsADamagedMeshAndRejectsASheet) {
  Fixture fx;
  Mesh damaged = MakeSphere(0.04f, 24, 48);
  for (int f = 0; f < damaged.num_faces(); f += 7)
    std::swap(damaged.faces(f, 1), damaged.faces(f, 2));
  fx.objects.Add("scan", damaged, kNumPoints, kSeed);
  const auto entry = fx.objects.Find("scan");
  ASSERT_NE(entry, nullptr);
  EXPECT_TRUE(IsClosedAndOriented(entry->mesh));
  // Its scenes are built at registration: the mesh as registered, and mirrored for left hands.
  ASSERT_NE(entry->Scene(false), nullptr);
  ASSERT_NE(entry->Scene(true), nullptr);
  EXPECT_EQ(entry->Scene(false)->mesh().vertices, entry->mesh.vertices);
  EXPECT_EQ(entry->Scene(false)->mesh().faces, entry->mesh.faces);
  EXPECT_EQ(entry->Scene(true)->mesh().vertices, MirroredMesh(entry->mesh).vertices);
  EXPECT_EQ(entry->Scene(true)->mesh().faces, MirroredMesh(entry->mesh).faces);
  // Every sample's normal points outwards from the sphere's centre.
  for (int i = 0; i < entry->samples.size(); ++i) {
    EXPECT_GT(entry->samples.points.row(i).dot(entry->samples.normals.row(i)), 0.0f) << i;
  }
  Mesh sheet;
  sheet.vertices.resize(3, 3);
  sheet.vertices << 0, 0, 0, 0.1f, 0, 0, 0, 0.1f, 0;
  sheet.faces.resize(1, 3);
  sheet.faces << 0, 1, 2;
  try {
    fx.objects.Add("card", sheet, kNumPoints, kSeed);
    FAIL() << "a sheet was registered";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("object 'card'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("encloses no volume"), std::string::npos) << e.what();
  }
  EXPECT_EQ(fx.objects.Find("card"), nullptr);
}

TEST(RefinerTest, AHandAnAbsurdDistanceAwayComesBackAndTheStreamGoesOn) {
  // A finite hand 1e20 m from the object once aborted the process inside Embree.
  Fixture fx;
  std::vector<StreamFrame> frames = Sequence("sphere", 8, 0);
  for (double distance : {1e20, 1e30}) {
    Refiner refiner(HandModel::Default(), fx.device, fx.objects, fx.options);
    frames[4].hand.trans = {distance, -distance, 0.5 * distance};
    const std::vector<RefinedFrame> out = RunAll(refiner, frames);
    ASSERT_EQ(out.size(), frames.size());
    EXPECT_NE(out[4].status, FrameStatus::kRefined);
    EXPECT_EQ(out.back().status, FrameStatus::kRefined);
  }
}

TEST(RefinerTest, WeightsServeTheirOwnHandAndRefuseAThirdOne) {
  Fixture fx;
  const HandModel reshaped = toch::testing::ReshapedHand();
  fx.options.streaming_weights = toch::testing::TinyWeights(
      ::testing::TempDir(), "refiner_test_reshaped", NetworkVariant::kStreaming, kSeed,
      StoredHandFingerprint(reshaped));
  try {
    Refiner refused(HandModel::Default(), fx.device, fx.objects, fx.options);
    ADD_FAILURE() << "weights of another hand were accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(
        std::string(e.what()).find("trained on the hand model " + TemplateFingerprint(reshaped)),
        std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("--hand"), std::string::npos) << e.what();
  }
  Refiner own(reshaped, fx.device, fx.objects, fx.options);
  std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  // The reshaped hand's wrist is 9.6 cm from the embedded hand's: move it back over the sphere.
  for (StreamFrame& f : frames) f.hand.trans[0] -= 0.0957;
  const std::vector<RefinedFrame> out = RunAll(own, frames);
  ASSERT_EQ(out.size(), frames.size());
  EXPECT_GT(std::count_if(out.begin(), out.end(),
                          [](const RefinedFrame& f) { return f.status == FrameStatus::kRefined; }),
            0);
}

TEST(RefinerTest, LeftHandsArePosedWithTheLeftModelWhenThereIsOne) {
  Fixture fx;
  // A left model that is not the mirrored embedded hand (another shape and wrist).
  const HandModel left(Mirrored(toch::testing::ReshapedHand().data()), "left model");
  ASSERT_EQ(left.native_side(), Side::kLeft);
  std::vector<StreamFrame> frames = Sequence("sphere", kFrames, 0);
  for (StreamFrame& f : frames) {
    f.hand = Mirrored(f.hand);
    f.hand.trans[0] += 0.0957;  // The left model's wrist is 9.6 cm off the embedded hand's.
  }
  Refiner pair(HandSet(HandModel::Default(), left), fx.device, fx.objects, fx.options);
  Refiner left_only(left, fx.device, fx.objects, fx.options);
  Refiner mirrored(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> a = RunAll(pair, frames);
  const std::vector<RefinedFrame> b = RunAll(left_only, frames);
  const std::vector<RefinedFrame> c = RunAll(mirrored, frames);
  ASSERT_EQ(a.size(), frames.size());
  int differs_from_mirrored = 0;
  for (size_t t = 0; t < a.size(); ++t) {
    EXPECT_EQ(a[t].status, b[t].status) << t;
    EXPECT_EQ(a[t].hand.pose, b[t].hand.pose) << t;
    EXPECT_EQ(a[t].hand.trans, b[t].hand.trans) << t;
    EXPECT_EQ(a[t].hand.side, Side::kLeft) << t;
    differs_from_mirrored += a[t].hand.pose != c[t].hand.pose || a[t].hand.trans != c[t].hand.trans;
  }
  EXPECT_GT(differs_from_mirrored, 0);
  // Right hands still use the right model: the pair answers them as the embedded hand alone.
  const std::vector<StreamFrame> right = Sequence("box", kFrames, 10 * fx.options.max_gap_ns);
  Refiner pair_again(HandSet(HandModel::Default(), left), fx.device, fx.objects, fx.options);
  Refiner embedded(HandModel::Default(), fx.device, fx.objects, fx.options);
  const std::vector<RefinedFrame> r1 = RunAll(pair_again, right);
  const std::vector<RefinedFrame> r2 = RunAll(embedded, right);
  ASSERT_EQ(r1.size(), r2.size());
  for (size_t t = 0; t < r1.size(); ++t) EXPECT_EQ(r1[t].hand.pose, r2[t].hand.pose) << t;
}

TEST(HandSetTest, EachModelMustDescribeItsSide) {
  const HandModel left(Mirrored(HandModel::Default().data()), "left");
  EXPECT_THROW(HandSet(left, std::nullopt), HandModelError);
  EXPECT_THROW(HandSet(HandModel::Default(), HandModel::Default()), HandModelError);
  const HandSet set(HandModel::Default(), left);
  EXPECT_TRUE(set.has_left_model());
  EXPECT_EQ(set.For(Side::kLeft).native_side(), Side::kLeft);
  EXPECT_EQ(set.For(Side::kRight).native_side(), Side::kRight);
}

TEST(RefinerTest, OptionsAreValidated) {
  RefinerOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.lookahead = 2;
  const Status s = o.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("offline_weights"), std::string::npos) << s.message();
  for (double scale : {0.0, 1.5, std::nan("")}) {
    RefinerOptions bad;
    bad.contact_cutoff_scale = scale;
    const Status e = bad.Validate();
    ASSERT_FALSE(e.ok()) << scale;
    EXPECT_NE(e.message().find("contact_cutoff_scale"), std::string::npos) << e.message();
  }
}

TEST(LatencyTest, PercentilesAreNearestRankSamplesBelow) {
  std::vector<std::int64_t> ns;
  for (int i = 100; i >= 1; --i) ns.push_back(i * 1'000'000);  // 1..100 ms, reversed
  const LatencySummary s = SummariseLatency(ns);
  EXPECT_EQ(s.count, 100u);
  EXPECT_DOUBLE_EQ(s.p50_ms, 50.0);  // sorted[floor(0.5 * 99)] = sorted[49]
  EXPECT_DOUBLE_EQ(s.p90_ms, 90.0);
  EXPECT_DOUBLE_EQ(s.p99_ms, 99.0);
  EXPECT_DOUBLE_EQ(s.max_ms, 100.0);
  EXPECT_DOUBLE_EQ(s.mean_ms, 50.5);
  EXPECT_EQ(SummariseLatency({}).count, 0u);
  EXPECT_DOUBLE_EQ(SummariseLatency({}).p99_ms, 0.0);
  // The same rule on any sorted samples: p50 of two is the smaller one.
  EXPECT_DOUBLE_EQ(PercentileOfSorted(std::vector<double>{1.0, 3.0}, 0.5), 1.0);
  EXPECT_DOUBLE_EQ(PercentileOfSorted(std::vector<double>{1.0, 2.0, 3.0, 4.0, 5.0}, 0.99), 4.0);
  EXPECT_DOUBLE_EQ(PercentileOfSorted(std::vector<double>{}, 0.5), 0.0);
}

TEST(LatencyTest, StagesThatDidNotRunAddNoSample) {
  StageLatencies latencies;
  latencies.Add({1'000'000, 2'000'000, 0, 3'500'000});  // a passthrough frame: no fit
  latencies.Add({1'000'000, 2'000'000, 5'000'000, 9'000'000});
  const auto stages = latencies.stages();
  EXPECT_STREQ(stages[2].name, "fit");
  EXPECT_EQ(stages[0].samples_ns->size(), 2u);
  EXPECT_EQ(stages[2].samples_ns->size(), 1u);
  EXPECT_DOUBLE_EQ(SummariseLatency(*stages[2].samples_ns).p50_ms, 5.0);
  EXPECT_DOUBLE_EQ(SummariseLatency(*stages[3].samples_ns).max_ms, 9.0);
  // The fit of a hand given as keypoints is a stage once a frame had one, the first.
  EXPECT_EQ(stages.size(), 4u);
  StageTimes keypoints{1'000'000, 2'000'000, 5'000'000, 9'000'000};
  keypoints.observation_ns = 400'000;
  latencies.Add(keypoints);
  const auto with_keypoints = latencies.stages();
  ASSERT_EQ(with_keypoints.size(), 5u);
  EXPECT_STREQ(with_keypoints[0].name, "keypoints");
  EXPECT_DOUBLE_EQ(SummariseLatency(*with_keypoints[0].samples_ns).max_ms, 0.4);
  EXPECT_STREQ(with_keypoints.back().name, "total");
}

}  // namespace
}  // namespace toch::filter
