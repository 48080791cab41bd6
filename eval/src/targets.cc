#include "toch/eval/targets.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace toch::eval {
namespace {

bool KnownMethod(const std::string& method) {
  const std::vector<std::string>& m = EvalMethods();
  return std::find(m.begin(), m.end(), method) != m.end();
}

bool Holds(double measured, const std::string& op, double threshold) {
  if (op == "<=") return measured <= threshold;
  if (op == "<") return measured < threshold;
  if (op == ">=") return measured >= threshold;
  return measured > threshold;
}

/// `measured − threshold` on the side `op` requires: positive when it holds with room.
double Margin(double measured, const std::string& op, double threshold) {
  return op[0] == '>' ? measured - threshold : threshold - measured;
}

std::string QuantityText(const TargetSpec& spec, const EvalMetricInfo& info) {
  switch (spec.quantity) {
    case TargetQuantity::kValue:
      return std::string(info.name) + " (" + info.unit + ")";
    case TargetQuantity::kDifference:
      return std::string(info.name) + " - " + spec.reference + " (" + info.unit + ")";
    case TargetQuantity::kChangePercent:
      return std::string(info.name) + " change vs " + spec.reference + " (%)";
    case TargetQuantity::kRatio:
      return std::string(info.name) + " ratio vs " + spec.reference;
  }
  return "";
}

std::string Describe(const TargetSpec& spec, const std::string& set, const EvalMetricInfo& info) {
  std::ostringstream out;
  out << set << ": " << spec.method << " " << info.name;
  switch (spec.quantity) {
    case TargetQuantity::kValue:
      out << " " << spec.op << " " << spec.threshold << " " << info.unit;
      break;
    case TargetQuantity::kDifference:
      out << " " << spec.op << " " << spec.reference << "'s";
      if (spec.threshold != 0.0) {
        out << " " << (spec.threshold > 0.0 ? "+" : "") << spec.threshold << " " << info.unit;
      }
      break;
    case TargetQuantity::kChangePercent:
      out << " change vs " << spec.reference << " " << spec.op << " ";
      if (spec.threshold > 0.0) out << "+";
      out << spec.threshold << " %";
      break;
    case TargetQuantity::kRatio:
      out << " " << spec.op << " " << spec.threshold << " x " << spec.reference << "'s";
      break;
  }
  return out.str();
}

TargetResult Check(const TargetSpec& spec, const std::string& set, const EvalReport& report) {
  TargetResult r;
  const EvalMetricInfo& info = MetricInfo(spec.metric);
  r.target = Describe(spec, set, info);
  r.set = set;
  r.method = spec.method;
  r.reference = spec.quantity == TargetQuantity::kValue ? "" : spec.reference;
  r.metric = info.key;
  r.quantity = QuantityText(spec, info);
  r.op = spec.op;
  r.threshold = spec.threshold;
  const auto& methods = report.results.at(set);
  const MethodResult& judged = methods.at(spec.method);
  if (!judged.missing.empty()) {
    r.note = spec.method + " missing: " + judged.missing;
    return r;
  }
  const bool relative = spec.quantity != TargetQuantity::kValue;
  const MethodResult& reference = methods.at(relative ? spec.reference : spec.method);
  if (!reference.missing.empty()) {
    r.note = spec.reference + " missing: " + reference.missing;
    return r;
  }
  const std::optional<double> v = MetricValue(judged.scores, spec.metric);
  const std::optional<double> ref = MetricValue(reference.scores, spec.metric);
  if (!v || !ref) {
    r.note = "no frame defines the metric";
    return r;
  }
  switch (spec.quantity) {
    case TargetQuantity::kValue:
      r.measured = *v;
      break;
    case TargetQuantity::kDifference:
      r.measured = *v - *ref;
      break;
    case TargetQuantity::kChangePercent:
    case TargetQuantity::kRatio:
      if (*ref == 0.0) {
        r.note = spec.reference + "'s value is 0: the ratio or change is undefined";
        // Any positive value is an unbounded factor over zero.
        if (spec.quantity == TargetQuantity::kRatio && spec.op[0] == '>' && *v > 0.0) {
          r.met = true;
        }
        return r;
      }
      r.measured = spec.quantity == TargetQuantity::kRatio ? *v / *ref : 100.0 * (*v - *ref) / *ref;
      break;
  }
  r.met = Holds(*r.measured, spec.op, spec.threshold);
  r.margin = Margin(*r.measured, spec.op, spec.threshold);
  return r;
}

}  // namespace

const char* TargetQuantityName(TargetQuantity quantity) {
  switch (quantity) {
    case TargetQuantity::kValue:
      return "value";
    case TargetQuantity::kDifference:
      return "difference";
    case TargetQuantity::kChangePercent:
      return "change_pct";
    case TargetQuantity::kRatio:
      return "ratio";
  }
  return "";
}

std::optional<TargetQuantity> TargetQuantityByName(const std::string& name) {
  for (TargetQuantity q : {TargetQuantity::kValue, TargetQuantity::kDifference,
                           TargetQuantity::kChangePercent, TargetQuantity::kRatio}) {
    if (name == TargetQuantityName(q)) return q;
  }
  return std::nullopt;
}

Status TargetSpec::Validate() const {
  if (set.empty())
    return Status::Error("a target's set is empty (a set's name, or \"*\": every set)");
  if (!KnownMethod(method)) return Status::Error("a target's method '" + method + "' is unknown");
  if (quantity != TargetQuantity::kValue) {
    if (!KnownMethod(reference)) {
      return Status::Error("a target's reference '" + reference + "' is unknown");
    }
    if (reference == method) {
      return Status::Error("a target compares " + method + " with itself");
    }
  }
  if (op != "<=" && op != "<" && op != ">=" && op != ">") {
    return Status::Error("a target's op '" + op + "' is not one of <=, <, >=, >");
  }
  if (!std::isfinite(threshold)) return Status::Error("a target's threshold is not finite");
  return Status::Ok();
}

std::vector<TargetResult> EvaluateTargets(const EvalReport& report,
                                          const std::vector<TargetSpec>& specs) {
  std::vector<TargetResult> out;
  for (const std::string& set : report.sets) {
    for (const TargetSpec& spec : specs) {
      if (spec.set == "*" || spec.set == set) out.push_back(Check(spec, set, report));
    }
  }
  return out;
}

}  // namespace toch::eval
