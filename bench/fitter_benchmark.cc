// One warm-started frame of the fitter on a grasp-like scene, one core: the exact field of a hand
// cupped 2 mm above a ball (1500 object points, about 300 of them in correspondence), the
// tracker's observation perturbed by tracking noise, and the previous refined frame a slightly
// different pose, so that the frame has real work to do. The penetration term is on.
//
//   build/bench/fitter_benchmark --benchmark_filter=WarmFrame
//
// The counters give the correspondences fitted, the vertices left inside the ball, the iterations,
// the residual rows evaluated (what the work budget counts: the CPU time over them is the cost of
// a row on this host, FitterOptions::work_budget_rows) and the fraction of frames that converged
// within the default budget.
//
//   build/bench/fitter_benchmark --benchmark_filter=KeypointFitWarm
//
// times the keypoint fit's warm frame (keypoint_fitter.h), which a keypoint tracker's frames take
// before the refiner sees them.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <random>
#include <vector>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/core/primitives.h"
#include "toch/core/sampling.h"
#include "toch/filter/fitter.h"
#include "toch/filter/keypoint_fitter.h"

namespace toch {
namespace {

constexpr int kNumPoints = 1500;
constexpr float kBallRadius = 0.04f;
constexpr uint64_t kSeed = 1;

HandParams Noisy(HandParams p, uint64_t seed, double pose_sigma, double trans_sigma) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (double& x : p.pose) x += pose_sigma * normal(rng);
  for (double& t : p.trans) t += trans_sigma * normal(rng);
  return p;
}

void BM_WarmFrame(benchmark::State& state) {
  const HandModel& model = HandModel::Default();
  const RayDevice device;
  // All fingers flexed by 0.3 rad; the ball sits under the palm, 2 mm from the nearest vertex.
  HandParams truth;
  for (int finger = 0; finger < 5; ++finger) {
    for (int j = 0; j < 3; ++j) truth.pose[3 * (1 + 3 * finger + j) + 2] = 0.3;
  }
  Mesh object = MakeSphere(kBallRadius, 48, 96);
  object.vertices.rowwise() += Eigen::RowVector3f(-0.087f, -0.072f, -0.002f);
  const RayScene object_scene(device, object);

  const SurfaceSamples samples = SampleSurface(object, kNumPoints, kSeed);
  FieldComputer computer(device, object, model.data().faces, model.data().v_template);
  const TochField exact =
      computer.Compute(samples.points, samples.normals, model.Pose(truth).vertices);
  PredictedField field;
  field.points = samples.points;
  field.normals = samples.normals;
  field.contact_probability.resize(exact.size());
  for (int i = 0; i < exact.size(); ++i) field.contact_probability(i) = exact.c[i];
  field.distance = exact.d;
  field.hand_points = exact.y;

  const Fitter fitter(model, device);
  FitHistory history;
  history.previous = Noisy(truth, kSeed + 1, 0.02, 0.002);  // last frame's refined hand
  const HandParams observed = Noisy(truth, kSeed + 2, 0.1, 0.01);

  int iterations = 0, converged = 0, frames = 0, correspondences = 0, penetrating = 0;
  double work_rows = 0.0;
  for (auto _ : state) {
    const FitResult result = fitter.Fit(field, observed, history, &object_scene);
    benchmark::DoNotOptimize(result.params.pose.data());
    iterations += result.iterations;
    work_rows += static_cast<double>(result.work_rows);
    converged += result.usable() ? 1 : 0;
    correspondences = result.num_correspondences;
    penetrating = result.num_penetrating;
    ++frames;
  }
  state.counters["correspondences"] = correspondences;
  state.counters["penetrating"] = penetrating;
  state.counters["iterations"] = static_cast<double>(iterations) / frames;
  state.counters["work_rows"] = work_rows / frames;
  state.counters["converged"] = static_cast<double>(converged) / frames;
}
BENCHMARK(BM_WarmFrame)->Unit(benchmark::kMillisecond);

// One warm-started frame of the keypoint fit (keypoint_fitter.h): a hand moving through a
// grasp, its 21 keypoints observed with 5 mm of noise, each frame starting from the last.
void BM_KeypointFitWarm(benchmark::State& state) {
  constexpr int kFrames = 64;
  constexpr double kNoiseSigmaM = 0.005;
  const HandModel& model = HandModel::Default();
  std::vector<KeypointObservation> frames(kFrames);
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> noise(0.0, kNoiseSigmaM);
  for (int t = 0; t < kFrames; ++t) {
    HandParams p;
    for (int i = 3; i < kNumPose; ++i) p.pose[i] = 0.6 * t / kFrames * (i % 3 == 2 ? 1.0 : 0.1);
    p.trans = {0.1, 0.02 * t / kFrames, 0.5};
    frames[t].positions = model.Pose(p).keypoints;
    for (int k = 0; k < kNumKeypoints; ++k) {
      for (int c = 0; c < 3; ++c) frames[t].positions(k, c) += noise(rng);
    }
  }
  KeypointFitter fitter(model);
  fitter.Fit(frames[0]);
  int t = 1, iterations = 0, fits = 0;
  for (auto _ : state) {
    iterations += fitter.Fit(frames[t]).iterations;
    ++fits;
    t = t + 1 < kFrames ? t + 1 : 1;
  }
  state.counters["iterations"] = static_cast<double>(iterations) / std::max(1, fits);
}
BENCHMARK(BM_KeypointFitWarm)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace toch

BENCHMARK_MAIN();
