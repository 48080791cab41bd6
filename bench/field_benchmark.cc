// The TOCH field for 2000 object points against the default hand, on a procedural object of about
// 100k triangles (a torus: its hole gives the concavity check real work), one core.
//
//   build/bench/field_benchmark --benchmark_filter=Field
//
// The authors' procedure takes about 2 s per frame (paper) and 0.11–0.52 s through trimesh here.
// The inside-test benchmarks read the YCB sugar box from data/ycb.

#include <benchmark/benchmark.h>

#include <random>
#include <string>
#include <vector>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/core/mesh.h"
#include "toch/core/mesh_repair.h"
#include "toch/core/primitives.h"
#include "toch/core/sampling.h"

namespace toch {
namespace {

constexpr int kNumPoints = 2000;
constexpr uint64_t kSeed = 1;

/// A grasp as a noisy tracker reports it: the default hand's curled fingers wrap the torus's tube
/// and sink into it (about 2 cm), so the field has inside points (the search along -n) as well as
/// outside ones.
struct Scene {
  Mesh object;
  Mesh hand;
  SurfaceSamples samples;
};

Scene MakeScene(int major_segments, int minor_segments) {
  Scene s;
  s.object = MakeTorus(0.06f, 0.025f, major_segments, minor_segments);
  HandParams params;
  for (int finger = 0; finger < 4; ++finger) {
    for (int j = 0; j < 3; ++j) params.pose[3 * (1 + 3 * finger + j) + 2] = 0.5;
  }
  // Fingers along -x, palm facing -y: the palm over the tube at x = +0.06.
  params.trans = {0.12, 0.03, 0.0};
  s.hand = HandModel::Default().PosedMesh(params);
  s.samples = SampleSurface(s.object, kNumPoints, kSeed);
  return s;
}

void BM_Field(benchmark::State& state) {
  const Scene scene = MakeScene(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const RayDevice device;
  FieldComputer computer(device, scene.object, scene.hand.faces,
                         HandModel::Default().data().v_template);
  int correspondences = 0;
  for (auto _ : state) {
    const TochField field =
        computer.Compute(scene.samples.points, scene.samples.normals, scene.hand.vertices);
    correspondences = field.num_correspondences();
    benchmark::DoNotOptimize(field.d.data());
  }
  state.counters["object_triangles"] = scene.object.num_faces();
  state.counters["correspondences"] = correspondences;
  state.counters["points"] = kNumPoints;
}
// 2 x 320 x 160 = 102,400 triangles; and a small object for comparison.
BENCHMARK(BM_Field)->Args({320, 160})->Args({64, 32})->Unit(benchmark::kMillisecond);

/// The same field when the hand deforms every frame: includes the BVH refit.
void BM_FieldWithMovingHand(benchmark::State& state) {
  const Scene scene = MakeScene(320, 160);
  const RayDevice device;
  FieldComputer computer(device, scene.object, scene.hand.faces,
                         HandModel::Default().data().v_template);
  Points3f moved = scene.hand.vertices;
  float offset = 0.0f;
  for (auto _ : state) {
    offset = offset > 0.01f ? 0.0f : offset + 1e-4f;
    moved.col(1) = scene.hand.vertices.col(1).array() + offset;
    const TochField field = computer.Compute(scene.samples.points, scene.samples.normals, moved);
    benchmark::DoNotOptimize(field.d.data());
  }
}
BENCHMARK(BM_FieldWithMovingHand)->Unit(benchmark::kMillisecond);

/// Posing the default hand (LBS with shape blend shapes), the other per-frame cost.
void BM_PoseDefaultHand(benchmark::State& state) {
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> normal(0.0, 0.3);
  HandParams params;
  for (double& x : params.pose) x = normal(rng);
  for (auto _ : state) {
    const PosedHand posed = HandModel::Default().Pose(params);
    benchmark::DoNotOptimize(posed.vertices.data());
  }
}
BENCHMARK(BM_PoseDefaultHand)->Unit(benchmark::kMicrosecond);

/// The two inside tests on a real scan (the YCB sugar box, 16,384 triangles), per query, at
/// points spread over its bounding box: `RayScene::Contains` (three rays, exact on a closed mesh),
/// which the fit's penetration term and the metrics use, against the generalised winding number
/// (every triangle, exact on any mesh), which `PrepareObjectMesh` uses once per registration.
std::vector<Vec3f> YcbQueries(const Mesh& mesh, int count) {
  const Eigen::RowVector3f lo = mesh.vertices.colwise().minCoeff();
  const Eigen::RowVector3f hi = mesh.vertices.colwise().maxCoeff();
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  std::vector<Vec3f> points;
  for (int i = 0; i < count; ++i) {
    const Eigen::RowVector3f t(unit(rng), unit(rng), unit(rng));
    points.push_back((lo.array() + t.array() * (hi - lo).array()).matrix().transpose());
  }
  return points;
}

const Mesh& SugarBox() {
  static const Mesh mesh = ReadMesh(std::string(TOCH_YCB_DIR) + "/004_sugar_box_textured.obj");
  return mesh;
}

void BM_InsideByRays(benchmark::State& state) {
  const RayDevice device;
  const RayScene scene(device, SugarBox());
  const std::vector<Vec3f> queries = YcbQueries(SugarBox(), 256);
  size_t i = 0;
  int inside = 0;
  for (auto _ : state) {
    inside += scene.Contains(queries[i++ % queries.size()]);
  }
  benchmark::DoNotOptimize(inside);
  state.counters["triangles"] = SugarBox().num_faces();
}
BENCHMARK(BM_InsideByRays)->Unit(benchmark::kMicrosecond);

void BM_InsideByWindingNumber(benchmark::State& state) {
  const std::vector<Vec3f> queries = YcbQueries(SugarBox(), 256);
  size_t i = 0;
  double sum = 0.0;
  for (auto _ : state) {
    sum += WindingNumber(SugarBox(), queries[i++ % queries.size()].cast<double>());
  }
  benchmark::DoNotOptimize(sum);
  state.counters["triangles"] = SugarBox().num_faces();
}
BENCHMARK(BM_InsideByWindingNumber)->Unit(benchmark::kMicrosecond);

/// Registering a scan: repair and the winding-number check (64 probes).
void BM_PrepareObjectMesh(benchmark::State& state) {
  for (auto _ : state) {
    Mesh mesh = SugarBox();
    benchmark::DoNotOptimize(PrepareObjectMesh(mesh, "sugar box").closed_and_oriented);
  }
}
BENCHMARK(BM_PrepareObjectMesh)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace toch

BENCHMARK_MAIN();
