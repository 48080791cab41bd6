#pragma once

/// The quality targets (docs/EVAL.md, "Targets"): each is one inequality on a quantity of one
/// method's metric on a noise set, usually against a reference method, checked on the measurement
/// of an `EvalReport`.
///
///   kValue          the method's own value, in the metric's unit;
///   kDifference     method − reference, in the metric's unit;
///   kChangePercent  100 · (method − reference) / reference, percent;
///   kRatio          method / reference.
///
/// A target holds when `measured <op> threshold`. Its margin is how far the measurement lies
/// past the threshold on the required side, in the quantity's unit: positive or zero when met,
/// negative when missed. A target whose method or reference is missing, or whose metric no frame
/// defines, is undecided (`met` empty) and says why. A ratio or change against a reference of 0 is
/// undefined, except that a positive value over 0 meets any ratio floor.

#include <optional>
#include <string>
#include <vector>

#include "toch/core/status.h"
#include "toch/eval/results.h"

namespace toch::eval {

enum class TargetQuantity { kValue, kDifference, kChangePercent, kRatio };

/// "value", "difference", "change_pct" or "ratio" (the names of the targets file).
const char* TargetQuantityName(TargetQuantity quantity);
/// The quantity named `name`, or `std::nullopt`.
std::optional<TargetQuantity> TargetQuantityByName(const std::string& name);

struct TargetSpec {
  /// The noise set; "*" applies the target to every set evaluated.
  std::string set;
  EvalMetric metric = EvalMetric::kMpjpe;
  /// The method judged.
  std::string method = "stream";
  /// The method compared against; unused for `kValue`.
  std::string reference = "raw";
  TargetQuantity quantity = TargetQuantity::kValue;
  /// One of "<=", "<", ">=", ">".
  std::string op = "<=";
  double threshold = 0.0;

  /// Ok, or what is wrong: an unknown method or reference (`EvalMethods()`), an unknown `op`, a
  /// non-finite threshold, an empty set, or a method compared with itself.
  Status Validate() const;
};

/// One target, checked.
struct TargetResult {
  /// What is required, in words ("B: stream MPJPE change vs raw <= -40 %").
  std::string target;
  std::string set;
  std::string method;
  std::string reference;
  /// The metric's JSON key.
  std::string metric;
  /// The quantity compared, with its unit: "change vs raw (%)", "ratio vs raw", "MPJPE (mm)", ...
  std::string quantity;
  std::string op;
  double threshold = 0.0;
  /// The measured quantity; `std::nullopt` when it cannot be computed (`note` says why).
  std::optional<double> measured;
  /// Whether the target is met; `std::nullopt` when it cannot be decided.
  std::optional<bool> met;
  /// How far past the threshold the measurement lies on the required side (see above).
  std::optional<double> margin;
  std::string note;
};

/// The targets of `specs` on every set of `report` they apply to, in the order of the report's
/// sets, then of `specs`. Precondition: every spec is valid.
std::vector<TargetResult> EvaluateTargets(const EvalReport& report,
                                          const std::vector<TargetSpec>& specs);

}  // namespace toch::eval
