#include "toch/eval/sequences.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "toch/replay/dataset.h"
#include "toch/replay/recording.h"

namespace toch::eval {

namespace fs = std::filesystem;

const std::vector<std::string>& DefaultNoiseSets() {
  static const std::vector<std::string> kSets = {"T0.01",  "T0.02", "R-low",
                                                 "R-high", "B",     "tracker"};
  return kSets;
}

fs::path FindDatasetRoot(const fs::path& recording, const std::string& object_mesh) {
  fs::path dir = fs::absolute(recording).parent_path();
  for (int up = 0; up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
    if (fs::is_regular_file(dir / object_mesh)) return dir;
    if (dir == dir.parent_path()) break;
  }
  throw std::runtime_error(recording.string() + ": its object mesh '" + object_mesh +
                           "' is in none of the recording's parent folders");
}

SequenceList DatasetSequences(const fs::path& data, const std::string& split,
                              const std::vector<std::string>& sets, int max_sequences) {
  SequenceList out;
  for (const std::string& set : sets.empty() ? DefaultNoiseSets() : sets) {
    const fs::path dir = data / split / set;
    const std::vector<fs::path> paths = replay::RecordingsIn(dir, max_sequences);
    if (paths.empty()) {
      spdlog::warn("no recordings in {}: set '{}' skipped", dir.string(), set);
      continue;
    }
    out.sets.push_back(set);
    for (const fs::path& path : paths) out.sequences.push_back({set, path, data});
  }
  return out;
}

SequenceList RecordingSequences(const std::vector<fs::path>& recordings,
                                const std::vector<std::string>& sets, int max_sequences) {
  SequenceList out;
  const std::set<std::string> wanted(sets.begin(), sets.end());
  std::map<std::string, int> per_set;
  for (const fs::path& path : recordings) {
    replay::RecordingHeader header = replay::ReadRecording(path).header;
    if (header.noise_set.empty()) header.noise_set = "unnamed";
    if (!wanted.empty() && wanted.count(header.noise_set) == 0) continue;
    if (max_sequences > 0 && per_set[header.noise_set] >= max_sequences) continue;
    ++per_set[header.noise_set];
    if (std::find(out.sets.begin(), out.sets.end(), header.noise_set) == out.sets.end()) {
      out.sets.push_back(header.noise_set);
    }
    out.sequences.push_back({header.noise_set, path, FindDatasetRoot(path, header.object_mesh)});
  }
  return out;
}

std::optional<std::uint64_t> ReadDatasetSeed(const fs::path& data) {
  const fs::path manifest_path = data / "manifest.json";
  if (!fs::is_regular_file(manifest_path)) return std::nullopt;
  std::ifstream in(manifest_path);
  const nlohmann::json manifest = nlohmann::json::parse(in, nullptr, false);
  if (manifest.is_object() && manifest.contains("seed") && manifest["seed"].is_number()) {
    return manifest["seed"].get<std::uint64_t>();
  }
  return std::nullopt;
}

}  // namespace toch::eval
