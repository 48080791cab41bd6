#pragma once

/// The per-stage scaling benchmark behind `toch bench --mode stages` (docs/BENCHMARKS.md): how
/// the wall-clock cost of each stage of the online refiner (`filter::Refiner`: the field, the
/// network step, the fit, and the whole frame) grows with the object's sample points N and with
/// its triangle count.
///
/// It lives in eval/, beside the quality benchmark, because it runs the whole refiner on
/// synthetic grasps: it needs filter/ (the refiner), replay/ (the objects, grasps and noise) and
/// service/ (the wire's frame conversion), and replay/ sits below filter/ in the dependency order.
///
/// **Protocol.** `sequences` synthetic grasps (the test families mug and bottle, alternately, with
/// the balanced noise B) are generated once, on the objects' default tessellation (objects.h).
/// Each grid cell pushes every sequence frame by frame through a fresh refiner (its weights loaded
/// once for all) whose object is the same object re-tessellated to the cell's triangle count
/// (`replay::MakeObjectWithFaces`) and sampled at the cell's N points: the hands, the noise and the
/// shapes are those of every other cell; only N and the tessellation differ. The cells run
/// interleaved, every cell on one sequence before the next sequence, so that a drift of the host's
/// speed reaches all cells alike.
///
/// **Grid.** N along `points` at the largest of `faces`, and the triangle count along `faces` at
/// the headline N; the cell they share is the headline: the shipped configuration on the largest
/// object.
///
/// **Units.** Times are milliseconds, per frame, as percentiles of latency.h (a stage that did not
/// run on a frame, the fit of a passthrough frame, adds no sample). Triangle counts are the
/// targets of `MakeObjectWithFaces`; each object's own count (within 5%) is in `object_faces`.

#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "toch/core/hand_set.h"
#include "toch/core/raycast.h"
#include "toch/core/status.h"
#include "toch/filter/latency.h"
#include "toch/filter/refiner.h"

namespace toch::eval {

struct StageBenchOptions {
  /// The object's sample points N of the N axis (each >= 1).
  std::vector<int> points = {500, 1000, 2000, 4000};
  /// Target triangle counts of the triangle axis, within
  /// [`replay::kMinTessellatedFaces`, `replay::kMaxTessellatedFaces`].
  std::vector<int> faces = {1000, 16000, 100000};
  /// N of the headline cell and of the triangle axis (the shipped `refiner.num_points`); it
  /// joins `points` when absent.
  int headline_points = 2000;
  /// Synthetic grasp sequences pushed through every cell (>= 1).
  int sequences = 4;
  /// Frames pushed per sequence, from its start (0: all; else at least 3, past the warm-up).
  int max_frames = 0;
  /// Seed of the objects, grasps and noise.
  std::uint64_t seed = 1;
  /// Seed of the objects' surface samples (`refiner.sample_seed`).
  std::uint64_t sample_seed = 0;
  /// Send each hand as its 21 keypoints (no parameters): their fit is the "keypoints" stage.
  bool keypoints = false;

  /// Names the field, its value and the rule broken.
  Status Validate() const;
};

/// One (N, triangles) cell.
struct StageBenchCell {
  int points = 0;
  int target_faces = 0;
  /// Each sequence's object's triangle count, in sequence order.
  std::vector<int> object_faces;
  /// Frames pushed.
  std::size_t frames = 0;
  /// The stages in latency.h's order ("keypoints" when sent, "field", "network", "fit",
  /// "total"), each summarised.
  std::vector<std::pair<std::string, filter::LatencySummary>> stages;
  /// Frames per status label (`filter::StatusLabel`).
  std::map<std::string, int> statuses;

  /// The summary of `stage`. Throws `std::out_of_range` for a stage not in `stages`.
  const filter::LatencySummary& Stage(const std::string& stage) const;
};

struct StageBenchResult {
  /// The options of the run, `points` sorted with the headline N in it and `faces` sorted.
  StageBenchOptions options;
  /// The N axis (ascending N, at the largest triangle count), then the rest of the triangle
  /// axis (ascending, at the headline N).
  std::vector<StageBenchCell> grid;
  /// The headline cell's index in `grid`.
  std::size_t headline = 0;

  const StageBenchCell& headline_cell() const { return grid.at(headline); }
  /// The cell of N = `points` and `target_faces`. Throws `std::out_of_range` when the grid has
  /// none.
  const StageBenchCell& Cell(int points, int target_faces) const;
};

/// Runs the grid. `refiner` holds the shipped refiner settings (its weights are loaded once);
/// `cell_done` is called after each cell of each sequence (for progress: `StageBenchSteps` calls
/// in all). Throws `std::invalid_argument` for invalid options (`Validate`) and what `Refiner`
/// throws. Preconditions: `hands` and `device` outlive the call.
StageBenchResult RunStageBench(const HandSet& hands, const RayDevice& device,
                               const filter::RefinerOptions& refiner,
                               const StageBenchOptions& options,
                               const std::function<void()>& cell_done = {});

/// The calls of `cell_done` in a run with `options`: cells times sequences.
long StageBenchSteps(const StageBenchOptions& options);

/// The report: the headline's p50 / p99 per stage, then one table per stage of its p50 / p99 along
/// the N axis and the triangle axis, and the frames and statuses of each cell.
std::string StageBenchMarkdown(const StageBenchResult& result);

/// {"stages": {STAGE: {"p50_ms", "p99_ms"}}   (the headline cell's)
///  "headline": {"points", "target_faces"},
///  "grid": [{"points", "target_faces", "object_faces": [...], "frames",
///            "stages": {STAGE: {"p50_ms", "p90_ms", "p99_ms", "max_ms", "mean_ms", "count"}},
///            "statuses": {LABEL: frames}}, ...],
///  "sequences", "max_frames", "seed", "input": "parameters" | "keypoints"}
nlohmann::json StageBenchJson(const StageBenchResult& result);

}  // namespace toch::eval
