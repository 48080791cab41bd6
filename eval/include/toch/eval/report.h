#pragma once

/// The outputs of `toch eval` (docs/EVAL.md, "Outputs"): the markdown report and the JSON.
///
/// Markdown: the metrics table, the metrics' definitions, the One Euro choice, the time per
/// sequence and frame of each method with its frame statuses, and the targets with their
/// margins.
///
/// JSON (`ToJson`):
///
///   {"sets": {SET: {METHOD: {"mpjpe_mm", "mpvpe_mm", "iv_cm3", "ciou_pct", "pen_mm",
///                            "accel_mm"}}},
///    "data_seed": <the dataset's seed, or null>, "model": <the streaming weights' path>,
///    "targets": [...], "protocol": {...}, "timing": {...}}
///
/// A metric without a defined value (no frame counted) is `null`; a method that could not run has
/// every metric `null` and a `"missing"` string that says why.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "toch/eval/results.h"
#include "toch/eval/targets.h"

namespace toch::eval {

std::string ToMarkdown(const EvalReport& report, const std::vector<TargetResult>& targets);
nlohmann::json ToJson(const EvalReport& report, const std::vector<TargetResult>& targets);

}  // namespace toch::eval
