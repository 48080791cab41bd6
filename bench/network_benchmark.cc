// One step of the streaming TOCH denoiser for a 2000-point field, one thread: the default hand
// grasping the tube of a torus (the scene of field_benchmark.cc). The weights are freshly
// initialised: a step's cost does not depend on their values.
//
//   build/bench/network_benchmark --benchmark_filter=StreamingStep
//
// Arguments: the width scale in percent of the authors' widths (100: 32-64-128-256 encoder,
// 128-64-32 decoder), the encoder's points, the query radius in mm (the decoder runs at the
// points within it of an input correspondence), and the decoder: 0 the authors', 1 one that reads
// the input field at its queries (`decoder_reads_input`), 2 one that also reads the input's trace
// (`trace_decay` 0.8, the shipped models). The target is <= 4 ms per step.

#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/core/primitives.h"
#include "toch/core/sampling.h"
#include "toch/filter/denoiser.h"
#include "toch/filter/training.h"

namespace toch::filter {
namespace {

constexpr int kNumPoints = 2000;
constexpr uint64_t kSeed = 1;

struct Scene {
  Mesh object;
  SurfaceSamples samples;
  TochField field;
};

Scene MakeScene() {
  Scene s;
  s.object = MakeTorus(0.06f, 0.025f, 128, 64);
  HandParams params;
  for (int finger = 0; finger < 4; ++finger) {
    for (int j = 0; j < 3; ++j) params.pose[3 * (1 + 3 * finger + j) + 2] = 0.5;
  }
  params.trans = {0.12, 0.03, 0.0};
  const Mesh hand = HandModel::Default().PosedMesh(params);
  s.samples = SampleSurface(s.object, kNumPoints, kSeed);
  const RayDevice device;
  FieldComputer computer(device, s.object, hand.faces, HandModel::Default().data().v_template);
  s.field = computer.Compute(s.samples.points, s.samples.normals, hand.vertices);
  return s;
}

std::filesystem::path WriteWeights(double scale, int encoder_points, double query_radius,
                                   int decoder) {
  TrainOptions options;
  options.network = ScaledWidths(NetworkOptions{}, scale);
  options.network.encoder_points = encoder_points;
  options.network.query_radius = query_radius;
  options.network.decoder_reads_input = decoder >= 1;
  options.network.trace_decay = decoder >= 2 ? 0.8 : 0.0;
  options.num_threads = 1;
  const auto path =
      std::filesystem::temp_directory_path() /
      ("toch_network_benchmark_" + std::to_string(int(scale * 100)) + "_" +
       std::to_string(encoder_points) + "_" + std::to_string(int(query_radius * 1e3)) + "_" +
       std::to_string(decoder) + ".pt");
  Trainer(options).SaveWeights(path);
  return path;
}

void BM_StreamingStep(benchmark::State& state) {
  const double scale = state.range(0) / 100.0;
  const Scene scene = MakeScene();
  DenoiserOptions options;
  options.num_threads = 1;
  StreamingDenoiser denoiser(WriteWeights(scale, static_cast<int>(state.range(1)),
                                          state.range(2) * 1e-3, static_cast<int>(state.range(3))),
                             options);
  denoiser.SetObject(ObjectGeometry::FromSamples(scene.object, scene.samples, kNumPoints));
  size_t queried = 0;
  for (auto _ : state) {
    const DenoisedField out = denoiser.Step(scene.field);
    queried = out.queried.size();
    benchmark::DoNotOptimize(out.c_prob.data());
  }
  state.counters["points"] = kNumPoints;
  state.counters["input_correspondences"] = scene.field.num_correspondences();
  state.counters["queried"] = static_cast<double>(queried);
}
BENCHMARK(BM_StreamingStep)
    ->ArgNames({"width_pct", "encoder_points", "query_radius_mm", "decoder"})
    ->Args({100, 512, 30, 0})
    ->Args({100, 256, 20, 0})
    ->Args({50, 512, 30, 0})
    ->Args({50, 512, 20, 0})
    ->Args({50, 256, 20, 0})
    ->Args({50, 256, 20, 1})
    ->Args({50, 256, 20, 2})
    ->Args({25, 512, 20, 0})
    ->Args({25, 256, 20, 0})
    ->Args({25, 256, 20, 1})
    ->Args({25, 256, 20, 2})
    ->Unit(benchmark::kMillisecond);

/// A batch of random inputs and targets of the training config's shape.
FieldBatch RandomBatch(int batch, int frames, int points) {
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  FieldBatch b;
  b.batch = batch;
  b.frames = frames;
  b.encoder_points = points;
  b.query_points = points;
  const size_t n = static_cast<size_t>(batch) * frames * points;
  for (size_t i = 0; i < n * kEncoderInputs; ++i) b.encoder_inputs.push_back(u(rng));
  for (size_t i = 0; i < n * kQueryGeometry; ++i) b.query_geometry.push_back(u(rng));
  for (size_t i = 0; i < n * kQueryField; ++i) b.query_field.push_back(u(rng));
  b.query_trace.assign(n * kQueryTrace, 0.0f);
  for (size_t i = 0; i < n; ++i) {
    b.query_valid.push_back(1.0f);
    b.target_c.push_back(u(rng) > 0.5f ? 1.0f : 0.0f);
    b.target_d.push_back(0.05f * u(rng));
  }
  for (size_t i = 0; i < 3 * n; ++i) b.target_y.push_back(0.1f * u(rng));
  return b;
}

/// One optimiser step at half widths on windows of 30 frames: arguments batch size, threads, and
/// encoder points (as many decoder queries). Run it with glibc's mmap disabled
/// (`MALLOC_MMAP_MAX_=0`), as `toch train` does: otherwise every large activation is a fresh
/// mapping and page faults dominate.
void BM_TrainStep(benchmark::State& state) {
  TrainOptions options;
  options.network = ScaledWidths(NetworkOptions{}, 0.5);
  options.num_threads = static_cast<int>(state.range(1));
  Trainer trainer(options);
  const FieldBatch batch =
      RandomBatch(static_cast<int>(state.range(0)), 30, static_cast<int>(state.range(2)));
  for (auto _ : state) benchmark::DoNotOptimize(trainer.Step(batch).loss.total);
  state.counters["frames"] = batch.batch * batch.frames;
}
BENCHMARK(BM_TrainStep)
    ->ArgNames({"batch", "threads", "points"})
    ->Args({1, 1, 512})
    ->Args({4, 1, 256})
    ->Args({4, 2, 256})
    ->Args({8, 2, 256})
    ->Args({4, 2, 512})
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace toch::filter

BENCHMARK_MAIN();
