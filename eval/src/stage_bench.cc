#include "toch/eval/stage_bench.h"

#include <algorithm>
#include <cstdio>
#include <optional>
#include <stdexcept>

#include "toch/core/hand_observation.h"
#include "toch/replay/noise.h"
#include "toch/replay/objects.h"
#include "toch/replay/synth.h"
#include "toch/service/wire.h"

namespace toch::eval {
namespace {

/// Frames per second of the synthetic sequences, for the noise's temporal correlation.
constexpr double kSequenceFps = 30.0;

/// A synthetic grasp with its noisy frames, on the object's default tessellation.
struct BenchSequence {
  replay::ObjectFamily family;
  std::uint64_t object_seed;
  std::string object_id;
  std::vector<transports::FrameMsg> noisy;
};

std::vector<BenchSequence> MakeSequences(const HandSet& hands, const RayDevice& device,
                                         const StageBenchOptions& o) {
  replay::SequenceSynthesizer synthesizer(hands.right(), replay::SequenceSynthesizer::Options{});
  const replay::NoiseSet noise = replay::StandardNoiseSet("B");
  std::vector<BenchSequence> out;
  for (int s = 0; s < o.sequences; ++s) {
    BenchSequence b;
    b.family = s % 2 ? replay::ObjectFamily::kBottle : replay::ObjectFamily::kMug;
    b.object_seed = o.seed + static_cast<std::uint64_t>(s);
    const replay::GraspTarget target(device, replay::MakeObject(b.family, b.object_seed));
    b.object_id = target.object().id;
    std::optional<replay::SyntheticSequence> sequence;
    for (std::uint64_t attempt = 0; !sequence; ++attempt) {
      sequence = synthesizer.Generate(target, "bench", o.seed + 1000 * s + attempt);
    }
    b.noisy = replay::ApplyNoise(noise, sequence->frames, kSequenceFps, o.seed + s);
    if (o.max_frames > 0 && static_cast<int>(b.noisy.size()) > o.max_frames) {
      b.noisy.resize(static_cast<std::size_t>(o.max_frames));
    }
    out.push_back(std::move(b));
  }
  return out;
}

/// The grid's cells, in `StageBenchResult::grid`'s order: (N, target faces).
std::vector<std::pair<int, int>> GridCells(const StageBenchOptions& o) {
  std::vector<std::pair<int, int>> cells;
  const int largest = o.faces.back();
  for (int n : o.points) cells.emplace_back(n, largest);
  for (int f : o.faces) {
    if (f != largest) cells.emplace_back(o.headline_points, f);
  }
  return cells;
}

/// `o` with `points` and `faces` sorted and deduplicated, the headline N in `points`.
StageBenchOptions Normalised(StageBenchOptions o) {
  o.points.push_back(o.headline_points);
  for (std::vector<int>* axis : {&o.points, &o.faces}) {
    std::sort(axis->begin(), axis->end());
    axis->erase(std::unique(axis->begin(), axis->end()), axis->end());
  }
  return o;
}

nlohmann::json SummaryJson(const filter::LatencySummary& s) {
  return {{"p50_ms", s.p50_ms}, {"p90_ms", s.p90_ms}, {"p99_ms", s.p99_ms},
          {"max_ms", s.max_ms}, {"mean_ms", s.mean_ms}, {"count", s.count}};
}

std::string Format(const char* format, double a, double b) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), format, a, b);
  return buffer;
}

std::string Count(long n) {
  std::string digits = std::to_string(n), out;
  for (std::size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
    out += digits[i];
  }
  return out;
}

}  // namespace

Status StageBenchOptions::Validate() const {
  if (points.empty()) return Status::Error("stage bench: points is empty");
  for (int n : points) {
    if (n < 1) return Status::Error("stage bench: points " + std::to_string(n) + " is not >= 1");
  }
  if (headline_points < 1) {
    return Status::Error("stage bench: headline_points " + std::to_string(headline_points) +
                         " is not >= 1");
  }
  if (faces.empty()) return Status::Error("stage bench: faces is empty");
  for (int f : faces) {
    if (f < replay::kMinTessellatedFaces || f > replay::kMaxTessellatedFaces) {
      return Status::Error("stage bench: faces " + std::to_string(f) + " is outside [" +
                           std::to_string(replay::kMinTessellatedFaces) + ", " +
                           std::to_string(replay::kMaxTessellatedFaces) + "]");
    }
  }
  if (sequences < 1) {
    return Status::Error("stage bench: sequences " + std::to_string(sequences) + " is not >= 1");
  }
  if (max_frames != 0 && max_frames < 3) {
    return Status::Error("stage bench: max_frames " + std::to_string(max_frames) +
                         " is neither 0 (all) nor >= 3 (past the warm-up)");
  }
  return Status::Ok();
}

const StageBenchCell& StageBenchResult::Cell(int points, int target_faces) const {
  for (const StageBenchCell& cell : grid) {
    if (cell.points == points && cell.target_faces == target_faces) return cell;
  }
  throw std::out_of_range("stage bench: no cell of N = " + std::to_string(points) + " and " +
                          std::to_string(target_faces) + " triangles");
}

const filter::LatencySummary& StageBenchCell::Stage(const std::string& stage) const {
  for (const auto& [name, summary] : stages) {
    if (name == stage) return summary;
  }
  throw std::out_of_range("stage bench: no stage '" + stage + "' in the cell");
}

long StageBenchSteps(const StageBenchOptions& options) {
  return static_cast<long>(GridCells(Normalised(options)).size()) * options.sequences;
}

StageBenchResult RunStageBench(const HandSet& hands, const RayDevice& device,
                               const filter::RefinerOptions& refiner,
                               const StageBenchOptions& options,
                               const std::function<void()>& cell_done) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  StageBenchResult result;
  result.options = Normalised(options);
  const StageBenchOptions& o = result.options;
  const std::vector<std::pair<int, int>> cells = GridCells(o);
  const filter::RefinerModels models = filter::RefinerModels::Load(refiner);
  const std::vector<BenchSequence> sequences = MakeSequences(hands, device, o);

  std::vector<filter::StageLatencies> latencies(cells.size());
  result.grid.resize(cells.size());
  for (std::size_t c = 0; c < cells.size(); ++c) {
    result.grid[c].points = cells[c].first;
    result.grid[c].target_faces = cells[c].second;
    if (cells[c] == std::make_pair(o.headline_points, o.faces.back())) result.headline = c;
  }
  for (const BenchSequence& sequence : sequences) {
    for (std::size_t c = 0; c < cells.size(); ++c) {
      StageBenchCell& cell = result.grid[c];
      const replay::SynthObject object =
          replay::MakeObjectWithFaces(sequence.family, sequence.object_seed, cell.target_faces);
      cell.object_faces.push_back(object.mesh.num_faces());
      // Registered under the id the frames name: the sequence's object, re-tessellated.
      filter::ObjectLibrary objects(device);
      objects.Add(sequence.object_id, object.mesh, cell.points, o.sample_seed);
      filter::Refiner stream(hands, device, objects, refiner, models);
      for (const transports::FrameMsg& m : sequence.noisy) {
        filter::StreamFrame frame = service::ToStreamFrame(m);
        if (o.keypoints) {
          HandObservation seen;
          seen.keypoints = hands.For(m.hand.side).Pose(m.hand).keypoints;
          frame.observation = seen;
        }
        for (const filter::RefinedFrame& f : stream.Push(frame)) {
          ++cell.statuses[filter::StatusLabel(f)];
          latencies[c].Add(f.times);
          ++cell.frames;
        }
      }
      if (cell_done) cell_done();
    }
  }
  for (std::size_t c = 0; c < cells.size(); ++c) {
    for (const auto& [name, samples] : latencies[c].stages()) {
      result.grid[c].stages.emplace_back(name, filter::SummariseLatency(*samples));
    }
  }
  return result;
}

std::string StageBenchMarkdown(const StageBenchResult& result) {
  const StageBenchOptions& o = result.options;
  const StageBenchCell& head = result.headline_cell();
  const std::string largest = Count(o.faces.back());
  std::string md;
  md += "Headline: N = " + Count(head.points) + " object points, about " + largest +
        " triangles, " + std::to_string(head.frames) + " frames of " +
        std::to_string(o.sequences) + " sequence(s), hands sent as " +
        (o.keypoints ? "keypoints" : "parameters") + ".\n\n";
  md += "| stage | p50 ms | p99 ms |\n|---|---:|---:|\n";
  for (const auto& [name, s] : head.stages) {
    md += "| " + name + Format(" | %.3f | %.3f |\n", s.p50_ms, s.p99_ms);
  }
  for (const auto& [stage, unused] : head.stages) {
    md += "\n### " + stage + "\n\n";
    md += "| grows with | N | triangles | p50 ms | p99 ms |\n|---|---:|---:|---:|---:|\n";
    const auto row = [&](const char* axis, const StageBenchCell& cell) {
      const filter::LatencySummary& s = cell.Stage(stage);
      md += std::string("| ") + axis + (&cell == &head ? " (headline)" : "") + " | " +
            Count(cell.points) + " | " + Count(cell.target_faces) +
            Format(" | %.3f | %.3f |\n", s.p50_ms, s.p99_ms);
    };
    for (int n : o.points) row("N", result.Cell(n, o.faces.back()));
    for (int f : o.faces) row("triangles", result.Cell(o.headline_points, f));
  }
  md += "\n| N | triangles | frames | statuses |\n|---:|---:|---:|---|\n";
  for (const StageBenchCell& cell : result.grid) {
    std::string statuses;
    for (const auto& [label, n] : cell.statuses) {
      statuses += (statuses.empty() ? "" : ", ") + label + " " + std::to_string(n);
    }
    md += "| " + Count(cell.points) + " | " + Count(cell.target_faces) + " | " +
          std::to_string(cell.frames) + " | " + statuses + " |\n";
  }
  return md;
}

nlohmann::json StageBenchJson(const StageBenchResult& result) {
  const StageBenchOptions& o = result.options;
  nlohmann::json out;
  out["stages"] = nlohmann::json::object();
  for (const auto& [name, s] : result.headline_cell().stages) {
    out["stages"][name] = {{"p50_ms", s.p50_ms}, {"p99_ms", s.p99_ms}};
  }
  out["headline"] = {{"points", result.headline_cell().points},
                     {"target_faces", result.headline_cell().target_faces}};
  out["grid"] = nlohmann::json::array();
  for (const StageBenchCell& cell : result.grid) {
    nlohmann::json c = {{"points", cell.points},
                        {"target_faces", cell.target_faces},
                        {"object_faces", cell.object_faces},
                        {"frames", cell.frames},
                        {"statuses", cell.statuses}};
    c["stages"] = nlohmann::json::object();
    for (const auto& [name, s] : cell.stages) c["stages"][name] = SummaryJson(s);
    out["grid"].push_back(std::move(c));
  }
  out["sequences"] = o.sequences;
  out["max_frames"] = o.max_frames;
  out["seed"] = o.seed;
  out["input"] = o.keypoints ? "keypoints" : "parameters";
  return out;
}

}  // namespace toch::eval
