#include "eval_report.h"

#include <cmath>
#include <cstdio>
#include <sstream>

namespace toch::app {
namespace {

/// A target on a metric of the stream against a reference method.
enum class Quantity {
  /// `100 · (stream − reference) / reference`, percent.
  kChangePercent,
  /// `stream / reference`.
  kRatio,
  /// The stream's own value.
  kValue,
  /// `stream − reference`, in the metric's unit.
  kDifference,
};

struct TargetSpec {
  std::string target;
  std::string set;
  EvalMetric metric;
  std::string reference;
  Quantity quantity;
  std::string op;
  double threshold;
};

/// The quality targets for a set (the stream against raw on the test objects; docs/EVAL.md).
std::vector<TargetSpec> PerSetTargets(const std::string& set) {
  struct Row {
    const char* set;
    double mpjpe;
    bool mpjpe_absolute;
    double iv_change;
    double ciou_ratio;
  };
  // MPJPE: a change in percent, or an absolute bound in mm; IV: a change in percent; C-IoU: a
  // factor over raw.
  static const Row kRows[] = {{"T0.01", -38.0, false, -28.0, 8.0},
                              {"T0.02", -60.0, false, 0.0, 7.0},
                              {"R-low", 10.0, true, -19.0, 2.3},
                              {"R-high", 10.0, true, -24.0, 4.8},
                              {"B", -40.0, false, -19.0, 15.0}};
  std::vector<TargetSpec> out;
  for (const Row& r : kRows) {
    if (set != r.set) continue;
    char text[96];
    if (r.mpjpe_absolute) {
      std::snprintf(text, sizeof(text), "%s MPJPE <= %g mm", r.set, r.mpjpe);
      out.push_back({text, set, EvalMetric::kMpjpe, "raw", Quantity::kValue, "<=", r.mpjpe});
    } else {
      std::snprintf(text, sizeof(text), "%s MPJPE %g%% or better vs raw", r.set, r.mpjpe);
      out.push_back(
          {text, set, EvalMetric::kMpjpe, "raw", Quantity::kChangePercent, "<=", r.mpjpe});
    }
    if (r.iv_change == 0.0) {
      std::snprintf(text, sizeof(text), "%s IV no worse than raw", r.set);
    } else {
      std::snprintf(text, sizeof(text), "%s IV %g%% or better vs raw", r.set, r.iv_change);
    }
    out.push_back({text, set, EvalMetric::kIv, "raw", Quantity::kChangePercent, "<=", r.iv_change});
    std::snprintf(text, sizeof(text), "%s C-IoU x%g or better vs raw", r.set, r.ciou_ratio);
    out.push_back({text, set, EvalMetric::kCiou, "raw", Quantity::kRatio, ">=", r.ciou_ratio});
  }
  out.push_back({set + " accel below raw", set, EvalMetric::kAccel, "raw", Quantity::kChangePercent,
                 "<", 0.0});
  out.push_back({set + " C-IoU within 10% of offline", set, EvalMetric::kCiou, "offline",
                 Quantity::kChangePercent, ">=", -10.0});
  out.push_back({set + " IV within 10% of offline", set, EvalMetric::kIv, "offline",
                 Quantity::kChangePercent, "<=", 10.0});
  out.push_back({set + " C-IoU above one_euro", set, EvalMetric::kCiou, "one_euro",
                 Quantity::kDifference, ">", 0.0});
  out.push_back({set + " IV below one_euro", set, EvalMetric::kIv, "one_euro",
                 Quantity::kDifference, "<", 0.0});
  return out;
}

std::string QuantityName(Quantity q, const std::string& reference, const EvalMetricInfo& info) {
  switch (q) {
    case Quantity::kChangePercent:
      return "change vs " + reference + " (%)";
    case Quantity::kRatio:
      return "ratio vs " + reference;
    case Quantity::kValue:
      return std::string("stream ") + info.label;
    case Quantity::kDifference:
      return std::string("stream - ") + reference + " (" + info.label + ")";
  }
  return "";
}

const EvalMetricInfo& Info(EvalMetric metric) {
  for (const EvalMetricInfo& info : EvalMetrics()) {
    if (info.metric == metric) return info;
  }
  return EvalMetrics().front();
}

bool Holds(double measured, const std::string& op, double threshold) {
  if (op == "<=") return measured <= threshold;
  if (op == "<") return measured < threshold;
  if (op == ">=") return measured >= threshold;
  return measured > threshold;
}

TargetResult Check(const TargetSpec& spec, const EvalReport& report) {
  TargetResult r;
  const EvalMetricInfo& info = Info(spec.metric);
  r.target = spec.target;
  r.set = spec.set;
  r.metric = info.key;
  r.quantity = QuantityName(spec.quantity, spec.reference, info);
  r.op = spec.op;
  r.threshold = spec.threshold;
  const auto& methods = report.results.at(spec.set);
  const MethodResult& stream = methods.at("stream");
  const MethodResult& reference = methods.at(spec.reference);
  if (!stream.missing.empty()) {
    r.note = "stream missing: " + stream.missing;
    return r;
  }
  if (spec.quantity != Quantity::kValue && !reference.missing.empty()) {
    r.note = spec.reference + " missing: " + reference.missing;
    return r;
  }
  const std::optional<double> s = MetricValue(stream.scores, spec.metric);
  const std::optional<double> ref = MetricValue(reference.scores, spec.metric);
  if (!s || (spec.quantity != Quantity::kValue && !ref)) {
    r.note = "no frame defines the metric";
    return r;
  }
  switch (spec.quantity) {
    case Quantity::kValue:
      r.measured = *s;
      break;
    case Quantity::kDifference:
      r.measured = *s - *ref;
      break;
    case Quantity::kChangePercent:
    case Quantity::kRatio:
      if (*ref == 0.0) {
        r.note = spec.reference + "'s value is 0: the ratio or change is undefined";
        // Any positive value is an unbounded factor over zero.
        if (spec.quantity == Quantity::kRatio && *s > 0.0) {
          r.met = true;
          r.miss = 0.0;
        }
        return r;
      }
      r.measured = spec.quantity == Quantity::kRatio ? *s / *ref : 100.0 * (*s - *ref) / *ref;
      break;
  }
  r.met = Holds(*r.measured, spec.op, spec.threshold);
  r.miss = *r.met ? 0.0 : std::abs(*r.measured - spec.threshold);
  return r;
}

std::string Format(std::optional<double> v, int precision = 3) {
  if (!v) return "n/a";
  std::ostringstream s;
  s.precision(precision);
  s << *v;
  return s.str();
}

nlohmann::json OrNull(std::optional<double> v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

}  // namespace

const std::vector<EvalMetricInfo>& EvalMetrics() {
  static const std::vector<EvalMetricInfo> kMetrics = {
      {EvalMetric::kMpjpe, "mpjpe_mm", "MPJPE mm", "MPJPE (mm)"},
      {EvalMetric::kMpvpe, "mpvpe_mm", "MPVPE mm", "MPVPE (mm)"},
      {EvalMetric::kIv, "iv_cm3", "IV cm³", "IV (cm^3)"},
      {EvalMetric::kCiou, "ciou_pct", "C-IoU %", "C-IoU (%)"},
      {EvalMetric::kPen, "pen_mm", "pen mm", "penetration (mm)"},
      {EvalMetric::kAccel, "accel_mm", "accel mm/frame²", "accel error (mm/frame^2)"}};
  return kMetrics;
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

std::vector<TargetResult> EvaluateTargets(const EvalReport& report) {
  std::vector<TargetResult> out;
  for (const std::string& set : report.sets) {
    for (const TargetSpec& spec : PerSetTargets(set)) out.push_back(Check(spec, report));
  }
  return out;
}

std::string ToMarkdown(const EvalReport& report, const std::vector<TargetResult>& targets) {
  const EvalProtocol& p = report.protocol;
  std::ostringstream md;
  md << "# toch eval\n\n";
  md << "Data: `" << p.data << "`, split `" << p.split << "`";
  if (report.data_seed) md << ", dataset seed " << *report.data_seed;
  md << ". Streaming model: `" << report.model << "`; offline model: `" << p.offline_model
     << "`. Config: `" << p.config << "`";
  if (p.max_sequences > 0) md << "; at most " << p.max_sequences << " sequences per set";
  md << ".\n\n";

  md << "## Metrics\n\n";
  md << "Every metric is a mean over frames, pooled over the sequences of a set, against the "
        "clean stream.\n\n| set | method |";
  for (const EvalMetricInfo& m : EvalMetrics()) md << " " << m.label << " |";
  md << " sequences | frames |\n|---|---|";
  for (std::size_t i = 0; i < EvalMetrics().size() + 2; ++i) md << "---|";
  md << "\n";
  for (const std::string& set : report.sets) {
    for (const std::string& method : EvalMethods()) {
      const MethodResult& r = report.results.at(set).at(method);
      md << "| " << set << " | " << method << " |";
      if (!r.missing.empty()) {
        md << " missing: " << r.missing << " |";
        for (std::size_t i = 1; i < EvalMetrics().size() + 2; ++i) md << " |";
        md << "\n";
        continue;
      }
      for (const EvalMetricInfo& m : EvalMetrics()) {
        md << " " << Format(MetricValue(r.scores, m.metric)) << " |";
      }
      md << " " << r.sequences << " | " << r.frames << " |\n";
    }
  }
  const replay::SequenceScoreOptions& s = p.score;
  md << "\nMPJPE over the 21 keypoints and MPVPE over every vertex, in the world frame. IV (the "
        "hand against the object's mesh, in the object's frame at the clean object pose) is "
        "computed on every "
     << s.iv_frame_stride << "-th frame only (frames 0, " << s.iv_frame_stride << ", "
     << 2 * s.iv_frame_stride << ", ...) at a " << 1e3 * s.iv.voxel_size_m
     << " mm voxel. C-IoU compares the contact maps (|d| <= " << 1e3 * s.contact.max_distance_m
     << " mm) of the method's hand and the clean hand on " << s.num_contact_points
     << " object samples (seed " << s.sample_seed
     << "); frames where both maps are empty are skipped. Penetration is the depth of the deepest "
        "hand vertex inside the object per frame (0 when none), averaged over frames. Accel is "
        "the acceleration error of the 21 keypoints (SmoothNet), mm/frame².\n\n";

  md << "## One Euro tuning\n\n";
  const auto write_list = [&md](const std::vector<double>& values) {
    md << "{";
    for (std::size_t i = 0; i < values.size(); ++i) md << (i ? ", " : "") << values[i];
    md << "}";
  };
  md << "Grid on the validation split, minimising the MPJPE: min_cutoff_hz in ";
  write_list(p.one_euro_min_cutoffs_hz);
  md << " x beta in ";
  write_list(p.one_euro_betas);
  md << " x articulation_min_cutoff_hz in ";
  write_list(p.one_euro_articulation_min_cutoffs_hz);
  md << " (the finger joints'; 0: min_cutoff_hz), derivative_cutoff_hz "
     << p.one_euro_derivative_cutoff_hz << ", "
     << (p.one_euro_per_set ? "chosen per set" : "one choice for every set") << ".";
  if (p.one_euro_shared_with_stream) {
    md << " `stream` smooths the tracked hand in the object's frame with the same choice (its "
          "`smoothing` block's cut-offs and beta replaced), so that it differs from `one_euro` by "
          "the field, the network and the fit; while the network reports contact, those cut-offs "
          "are multiplied by "
       << p.stream_contact_cutoff_scale << " (`smoothing.contact_cutoff_scale`).";
  }
  md << "\n\n";
  md << "| set | min_cutoff_hz | beta | articulation_min_cutoff_hz | val MPJPE mm | tuned on "
        "|\n|---|---|---|---|---|---|\n";
  for (const std::string& set : report.sets) {
    const auto it = p.one_euro.find(set);
    if (it == p.one_euro.end()) continue;
    const filter::OneEuroOptions& o = it->second.options;
    md << "| " << set << " | " << o.min_cutoff_hz << " | " << o.beta << " | "
       << o.articulation_min_cutoff_hz << " | " << Format(it->second.val_mpjpe_mm) << " | "
       << it->second.source << " |\n";
  }

  md << "\n## Time per sequence\n\n";
  md << "Wall time of the method itself (scoring excluded; for stream, the refiner's "
        "construction with each sequence included), over every set, measured on this run's "
        "machine.\n\n| method | sequences | s/sequence | ms/frame | scoring s/sequence | "
        "frame statuses |\n|---|---|---|---|---|---|\n";
  for (const std::string& method : EvalMethods()) {
    int sequences = 0;
    std::int64_t frames = 0;
    double run_s = 0.0, score_s = 0.0;
    std::map<std::string, std::int64_t> statuses;
    for (const std::string& set : report.sets) {
      const MethodResult& r = report.results.at(set).at(method);
      sequences += r.sequences;
      frames += r.frames;
      run_s += r.run_s;
      score_s += r.score_s;
      for (const auto& [name, n] : r.statuses) statuses[name] += n;
    }
    if (sequences == 0) {
      md << "| " << method << " | 0 | n/a | n/a | n/a | |\n";
      continue;
    }
    md << "| " << method << " | " << sequences << " | " << Format(run_s / sequences) << " | "
       << Format(1e3 * run_s / static_cast<double>(frames)) << " | " << Format(score_s / sequences)
       << " | ";
    for (const auto& [name, n] : statuses) md << name << " " << n << " ";
    md << "|\n";
  }

  md << "\n## Targets\n\n";
  md << "The stream against raw on the test objects, against the offline model and against the "
        "One Euro filter. `miss` is how far the measurement is from the threshold, in the "
        "quantity's unit.\n\n| target | quantity | measured | required | met | miss | note "
        "|\n|---|---|---|---|---|---|---|\n";
  for (const TargetResult& t : targets) {
    md << "| " << t.target << " | " << t.quantity << " | " << Format(t.measured) << " | " << t.op
       << " " << t.threshold << " | " << (t.met ? (*t.met ? "yes" : "**no**") : "undecided")
       << " | " << Format(t.miss) << " | " << t.note << " |\n";
  }
  return md.str();
}

nlohmann::json ToJson(const EvalReport& report, const std::vector<TargetResult>& targets) {
  nlohmann::json out;
  nlohmann::json& sets = out["sets"];
  sets = nlohmann::json::object();
  nlohmann::json timing = nlohmann::json::object();
  for (const std::string& set : report.sets) {
    for (const std::string& method : EvalMethods()) {
      const MethodResult& r = report.results.at(set).at(method);
      nlohmann::json m;
      for (const EvalMetricInfo& info : EvalMetrics()) {
        m[info.key] = r.missing.empty() ? OrNull(MetricValue(r.scores, info.metric)) : nullptr;
      }
      if (!r.missing.empty()) m["missing"] = r.missing;
      sets[set][method] = m;
      if (r.missing.empty()) {
        timing[set][method] = {{"sequences", r.sequences},
                               {"frames", r.frames},
                               {"run_s", r.run_s},
                               {"score_s", r.score_s},
                               {"statuses", r.statuses}};
      }
    }
  }
  out["data_seed"] = report.data_seed ? nlohmann::json(*report.data_seed) : nlohmann::json(nullptr);
  out["model"] = report.model;

  nlohmann::json& t = out["targets"];
  t = nlohmann::json::array();
  for (const TargetResult& r : targets) {
    t.push_back({{"target", r.target},
                 {"set", r.set},
                 {"metric", r.metric},
                 {"quantity", r.quantity},
                 {"op", r.op},
                 {"threshold", r.threshold},
                 {"measured", OrNull(r.measured)},
                 {"met", r.met ? nlohmann::json(*r.met) : nlohmann::json(nullptr)},
                 {"miss", OrNull(r.miss)},
                 {"note", r.note}});
  }

  const EvalProtocol& p = report.protocol;
  nlohmann::json one_euro = {
      {"grid",
       {{"min_cutoff_hz", p.one_euro_min_cutoffs_hz},
        {"beta", p.one_euro_betas},
        {"articulation_min_cutoff_hz", p.one_euro_articulation_min_cutoffs_hz},
        {"derivative_cutoff_hz", p.one_euro_derivative_cutoff_hz}}},
      {"per_set", p.one_euro_per_set},
      {"shared_with_stream", p.one_euro_shared_with_stream},
      {"stream_contact_cutoff_scale", p.stream_contact_cutoff_scale},
      {"objective", "val MPJPE (mm)"}};
  for (const auto& [set, c] : p.one_euro) {
    one_euro["chosen"][set] = {{"min_cutoff_hz", c.options.min_cutoff_hz},
                               {"beta", c.options.beta},
                               {"articulation_min_cutoff_hz", c.options.articulation_min_cutoff_hz},
                               {"val_mpjpe_mm", OrNull(c.val_mpjpe_mm)},
                               {"source", c.source}};
  }
  out["protocol"] = {{"data", p.data},
                     {"split", p.split},
                     {"config", p.config},
                     {"max_sequences", p.max_sequences},
                     {"offline_model", p.offline_model},
                     {"iv_frame_stride", p.score.iv_frame_stride},
                     {"iv_voxel_mm", 1e3 * p.score.iv.voxel_size_m},
                     {"contact_distance_mm", 1e3 * p.score.contact.max_distance_m},
                     {"contact_points", p.score.num_contact_points},
                     {"sample_seed", p.score.sample_seed},
                     {"one_euro", one_euro}};
  out["timing"] = timing;
  return out;
}

}  // namespace toch::app
