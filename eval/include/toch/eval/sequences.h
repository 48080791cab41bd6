#pragma once

/// The recordings `toch eval` scores, by noise set: a `toch synth` dataset's
/// `<data>/<split>/<set>/*.tochrec` (docs/DATA.md), or any recordings grouped by their header's
/// noise set. Each recording's object mesh (`header.object_mesh`) is relative to its dataset
/// root.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace toch::eval {

/// A recording to score and the dataset root its object mesh is relative to.
struct SequenceRef {
  std::string set;
  std::filesystem::path path;
  std::filesystem::path root;
};

/// The noise sets in order, and their recordings, set by set.
struct SequenceList {
  std::vector<std::string> sets;
  std::vector<SequenceRef> sequences;
};

/// The noise sets of `toch synth`, in report order: T0.01, T0.02, R-low, R-high, B, tracker.
const std::vector<std::string>& DefaultNoiseSets();

/// The dataset root of a recording made outside a dataset folder: the nearest of its parent
/// folders (up to four levels) that holds `object_mesh`. Throws `std::runtime_error` naming the
/// recording and the mesh when none does.
std::filesystem::path FindDatasetRoot(const std::filesystem::path& recording,
                                      const std::string& object_mesh);

/// `data/split/<set>` for each of `sets` (empty: `DefaultNoiseSets()`), at most `max_sequences`
/// a set (0: all). A set without recordings is left out with a warning.
SequenceList DatasetSequences(const std::filesystem::path& data, const std::string& split,
                              const std::vector<std::string>& sets, int max_sequences);

/// `recordings` grouped by their header's noise set ("unnamed" when it has none), in order of
/// first appearance, only those of `sets` (empty: all), at most `max_sequences` a set (0: all).
/// Throws `std::runtime_error` for an unreadable recording or one whose mesh is not found.
SequenceList RecordingSequences(const std::vector<std::filesystem::path>& recordings,
                                const std::vector<std::string>& sets, int max_sequences);

/// The `seed` of `data/manifest.json`, or `std::nullopt` when there is none.
std::optional<std::uint64_t> ReadDatasetSeed(const std::filesystem::path& data);

}  // namespace toch::eval
