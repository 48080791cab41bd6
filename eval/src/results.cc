#include "toch/eval/results.h"

namespace toch::eval {

const std::vector<std::string>& EvalMethods() {
  static const std::vector<std::string> kMethods = {
      "raw", "one_euro", "one_euro_pooled", "one_euro_adaptive", "fit_only", "stream", "offline"};
  return kMethods;
}

const std::vector<EvalMetricInfo>& EvalMetrics() {
  static const std::vector<EvalMetricInfo> kMetrics = {
      {EvalMetric::kMpjpe, "mpjpe_mm", "MPJPE", "mm", "MPJPE mm", "MPJPE (mm)"},
      {EvalMetric::kMpvpe, "mpvpe_mm", "MPVPE", "mm", "MPVPE mm", "MPVPE (mm)"},
      {EvalMetric::kIv, "iv_cm3", "IV", "cm³", "IV cm³", "IV (cm^3)"},
      {EvalMetric::kCiou, "ciou_pct", "C-IoU", "%", "C-IoU %", "C-IoU (%)"},
      {EvalMetric::kPen, "pen_mm", "penetration", "mm", "pen mm", "penetration (mm)"},
      {EvalMetric::kAccel, "accel_mm", "accel", "mm/frame²", "accel mm/frame²",
       "accel error (mm/frame^2)"}};
  return kMetrics;
}

std::optional<EvalMetric> MetricByKey(const std::string& key) {
  for (const EvalMetricInfo& info : EvalMetrics()) {
    if (key == info.key) return info.metric;
  }
  return std::nullopt;
}

const EvalMetricInfo& MetricInfo(EvalMetric metric) {
  for (const EvalMetricInfo& info : EvalMetrics()) {
    if (info.metric == metric) return info;
  }
  return EvalMetrics().front();
}

std::optional<double> MetricValue(const replay::SequenceScores& scores, EvalMetric metric) {
  switch (metric) {
    case EvalMetric::kMpjpe:
      return scores.mpjpe_mm.mean();
    case EvalMetric::kMpvpe:
      return scores.mpvpe_mm.mean();
    case EvalMetric::kIv:
      return scores.iv_cm3.mean();
    case EvalMetric::kCiou:
      return scores.ciou_pct.mean();
    case EvalMetric::kPen:
      return scores.pen_mm.mean();
    case EvalMetric::kAccel:
      return scores.accel_mm.mean();
  }
  return std::nullopt;
}

}  // namespace toch::eval
