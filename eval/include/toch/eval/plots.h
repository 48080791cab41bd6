#pragma once

/// PNG figures of `toch eval`, drawn with OpenCV.
///
///   metrics_<set>.png   one panel per metric: its per-sequence mean for every sequence of the
///                       set (x), one bar per method in the method's colour, with axis labels
///                       and a legend;
///   contact_<set>.png   the contact maps of one frame (the clean frame with the most contact of
///                       the set's first sequence that has any): the object's samples facing the
///                       viewer projected orthographically, seen from the side of the contact, one
///                       panel per method and one for the clean hand; red is contact, grey none,
///                       nearer points drawn brighter and on top.
///
/// Set names are sanitised for file names (anything outside `[A-Za-z0-9._-]` becomes `_`).

#include <filesystem>
#include <string>
#include <vector>

#include "toch/eval/results.h"

namespace toch::eval {

/// Writes both figures of every set of `report` under `dir` (created) and returns the paths
/// written. Throws `std::runtime_error` when a file cannot be written.
std::vector<std::filesystem::path> WriteEvalPlots(const EvalReport& report,
                                                  const std::filesystem::path& dir);

}  // namespace toch::eval
