#include "toch/eval/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "toch/filter/field_fusion.h"
#include "toch/filter/jitter_estimator.h"

namespace toch::eval {
namespace {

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

double Median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

/// The median over a set's sequences of each jitter, and of the surface noise it makes.
struct JitterSummary {
  filter::JitterEstimate jitter;
  double surface_m = 0.0;
  double keypoints_m = 0.0;
};

JitterSummary Summarise(const std::vector<InputJitter>& sequences,
                        const filter::FieldFusionOptions& fusion) {
  std::vector<double> trans, orient, artic, surface, keypoints;
  for (const InputJitter& j : sequences) {
    trans.push_back(j.params.trans_m);
    orient.push_back(j.params.global_orient_rad);
    artic.push_back(j.params.articulation_rad);
    surface.push_back(filter::SurfaceNoise(j.params, fusion));
    keypoints.push_back(j.keypoints_m);
  }
  return {{Median(trans), Median(orient), Median(artic)}, Median(surface), Median(keypoints)};
}

/// The methods of `set` that ran, in report order.
std::vector<std::string> MethodsRun(const EvalReport& report, const std::string& set) {
  std::vector<std::string> out;
  for (const std::string& method : EvalMethods()) {
    if (report.results.at(set).at(method).missing.empty()) out.push_back(method);
  }
  return out;
}

/// "## By phase": per set, the MPJPE and C-IoU of each method on the frames of each phase of the
/// synthetic interactions; nothing when no recording has phases.
std::string ByPhaseMarkdown(const EvalReport& report) {
  std::ostringstream md;
  bool any = false;
  for (const std::string& set : report.sets) {
    const std::vector<std::string> methods = MethodsRun(report, set);
    if (methods.empty() || report.results.at(set).at(methods.front()).scores.phases.empty())
      continue;
    if (!any) {
      md << "## By phase\n\nMPJPE mm / C-IoU % of the frames of each phase of the interaction "
            "(docs/DATA.md): where in a grasp a method's error lies. C-IoU is n/a where neither "
            "hand touches the object.\n\n";
      any = true;
    }
    md << "### " << set << "\n\n| phase | frames |";
    for (const std::string& method : methods) md << " " << method << " |";
    md << "\n|---|---|";
    for (std::size_t i = 0; i < methods.size(); ++i) md << "---|";
    md << "\n";
    const auto& first = report.results.at(set).at(methods.front()).scores.phases;
    for (const replay::Phase phase : replay::kAllPhases) {
      const auto it = first.find(replay::PhaseName(phase));
      if (it == first.end()) continue;
      md << "| " << it->first << " | " << it->second.mpjpe_mm.count << " |";
      for (const std::string& method : methods) {
        const auto& phases = report.results.at(set).at(method).scores.phases;
        const auto p = phases.find(it->first);
        if (p == phases.end()) {
          md << " n/a |";
          continue;
        }
        md << " " << Format(p->second.mpjpe_mm.mean()) << " / " << Format(p->second.ciou_pct.mean())
           << " |";
      }
      md << "\n";
    }
    md << "\n";
  }
  return md.str();
}

}  // namespace

std::string ToMarkdown(const EvalReport& report, const std::vector<TargetResult>& targets) {
  const EvalProtocol& p = report.protocol;
  std::ostringstream md;
  md << "# toch eval\n\n";
  md << "Data: `" << p.data << "`, split `" << p.split << "`";
  if (report.data_seed) md << ", dataset seed " << *report.data_seed;
  md << ". Streaming model: `" << report.model << "`; offline model: `" << p.offline_model
     << "`. Config: `" << p.config << "`; the refiner's: `" << p.stream_config << "`";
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

  md << ByPhaseMarkdown(report);

  md << "## One Euro tuning\n\n";
  const auto write_list = [&md](const std::vector<double>& values) {
    md << "{";
    for (std::size_t i = 0; i < values.size(); ++i) md << (i ? ", " : "") << values[i];
    md << "}";
  };
  md << "Grid on the validation split, minimising the MPJPE: min_cutoff_hz in ";
  write_list(p.one_euro_grid.min_cutoffs_hz);
  md << " x beta in ";
  write_list(p.one_euro_grid.betas);
  md << " x articulation_min_cutoff_hz in ";
  write_list(p.one_euro_grid.articulation_min_cutoffs_hz);
  md << " (the finger joints'; 0: min_cutoff_hz), derivative_cutoff_hz "
     << p.one_euro_grid.derivative_cutoff_hz
     << ". `one_euro` takes each set's own choice (it knows the set's noise); `one_euro_pooled` "
        "takes the one choice over every set's validation recordings together (what a user "
        "deploys); `one_euro_adaptive` the same, with cut-offs that adapt to each stream's own "
        "jitter (filter/one_euro.h), the grid's cut-offs holding at its reference noise ("
     << Format(1e3 * p.one_euro_adaptation.trans_m) << " mm on the translation, "
     << Format(p.one_euro_adaptation.global_orient_rad) << " rad on the global orientation, "
     << Format(p.one_euro_adaptation.articulation_rad)
     << " rad on the finger joints). None of them changes `stream` or `fit_only`.\n\n";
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
  const auto pooled_row = [&md](const std::string& label, const OneEuroChoice& c) {
    const filter::OneEuroOptions& o = c.options;
    md << "| " << label << " | " << o.min_cutoff_hz << " | " << o.beta << " | "
       << o.articulation_min_cutoff_hz << " | " << Format(c.val_mpjpe_mm) << " | " << c.source
       << " |\n";
  };
  pooled_row("every set (`one_euro_pooled`)", p.one_euro_pooled);
  pooled_row("every set, adaptive (`one_euro_adaptive`)", p.one_euro_adaptive);

  md << "\n## The refiner\n\n";
  const filter::RefinerOptions& r = p.stream;
  md << "`stream` and `fit_only` run the refiner settings of `" << p.stream_config
     << "` unchanged on every set. `fit_only` replaces the denoised field by the observed one "
        "(that of the smoothed tracked hand): the same fit without the learned prior. ";
  if (r.smooth) {
    md << "Smoothing in the object's frame: min_cutoff_hz " << r.smoothing.min_cutoff_hz
       << ", beta " << r.smoothing.beta << ", derivative_cutoff_hz "
       << r.smoothing.derivative_cutoff_hz << ", articulation_min_cutoff_hz "
       << r.smoothing.articulation_min_cutoff_hz;
    if (const auto& a = r.smoothing.adaptation) {
      md << ", adapting to each stream's jitter (these cut-offs at " << Format(1e3 * a->trans_m)
         << " mm, " << Format(a->global_orient_rad) << " rad on the global orientation and "
         << Format(a->articulation_rad) << " rad on the finger joints, within "
         << a->lowest_cutoff_hz << "-" << a->highest_cutoff_hz << " Hz)";
    }
    md << ", the cut-offs multiplied by " << r.contact_cutoff_scale << " in contact. ";
  } else {
    md << "No smoothing. ";
  }
  if (r.fusion.enabled) {
    md << "The fit follows the observed and denoised fields blended by each stream's own noise "
          "(the denoiser's error "
       << Format(1e3 * r.fusion.network_sigma_m) << " mm, levers "
       << Format(1e3 * r.fusion.wrist_lever_m) << " mm on the wrist and "
       << Format(1e3 * r.fusion.finger_lever_m) << " mm on the fingers). ";
  } else {
    md << "The fit follows the denoised field alone. ";
  }
  if (r.bound.enabled) {
    md << "A correction is bounded at " << Format(1e3 * r.bound.floor_m) << " mm plus "
       << Format(r.bound.noise_multiple) << " times the stream's surface noise (levers "
       << Format(1e3 * r.bound.wrist_lever_m) << " mm on the wrist and "
       << Format(1e3 * r.bound.finger_lever_m) << " mm on the fingers) from the tracked hand. ";
  } else {
    md << "The correction is not bounded. ";
  }
  if (r.gate.enabled) {
    md << "The fit drops a correspondence whose target lies more than "
       << Format(1e3 * r.gate.floor_m) << " mm plus " << Format(r.gate.noise_multiple)
       << " times that noise from the tracked hand ("
       << Format(1e3 * r.fitter.correspondence_gate_m) << " mm before the noise is known). ";
  } else if (r.fitter.correspondence_gate_m > 0.0) {
    md << "The fit drops a correspondence whose target lies more than "
       << Format(1e3 * r.fitter.correspondence_gate_m) << " mm from the tracked hand. ";
  }
  if (r.gate.enabled || r.fitter.correspondence_gate_m > 0.0) {
    md << "A tracked hand with no correspondence within that gate is away from the object: it is "
          "not smoothed as in contact"
       << (r.fusion.enabled ? ", and the denoiser gets no share. " : ". ");
  }
  md << "Fit budget: " << r.fitter.work_budget_rows << " residual rows evaluated and "
     << r.fitter.full_max_iterations
     << " iterations of the full stage, both deterministic, and a guard of "
     << 1e3 * r.fitter.time_budget_s
     << " ms of the fit's own CPU time, which depends on the host's load "
        "(filter/include/toch/filter/fitter.h). A fit that hits one sends its best point "
        "(`degraded (budget_exhausted)`).\n\n";
  md << "The denoiser's share is the mean weight of the denoised field in the field fitted "
        "(filter/include/toch/filter/field_fusion.h): 1 is the denoised field alone, 0 the "
        "observed one.\n\n";
  md << "A bounded frame is a refined frame whose correction the bound on the correction scaled "
        "back toward the tracked hand (filter/include/toch/filter/correction_bound.h).\n\n";
  md << "| set | method | fits | fits that hit the budget | of them, the CPU-time guard | "
        "denoiser's share | bounded frames |\n"
        "|---|---|---|---|---|---|---|\n";
  for (const std::string& set : report.sets) {
    for (const char* method : {"fit_only", "stream"}) {
      const MethodResult& m = report.results.at(set).at(method);
      if (!m.missing.empty()) continue;
      md << "| " << set << " | " << method << " | " << m.fits << " | " << m.fit_budget_hits << " | "
         << m.fit_cpu_guard_hits << " | " << Format(m.network_share_mean()) << " | " << m.bounded
         << " |\n";
    }
  }

  if (!report.input_jitter.empty()) {
    md << "\n## The input's jitter\n\n";
    md << "The noisy hand's jitter per frame and coordinate (filter/include/toch/filter/"
          "jitter_estimator.h, over each whole sequence, world frame), the median over the "
          "set's sequences; the surface noise it makes for the fusion, and the denoiser's share "
          "at that noise (field_fusion.h). A drift slower than a few frames is not jitter.\n\n";
    md << "| set | sequences | wrist translation mm | wrist orientation rad | finger joints rad | "
          "keypoints mm | surface noise mm | denoiser's share |\n"
          "|---|---|---|---|---|---|---|---|\n";
    for (const std::string& set : report.sets) {
      const auto it = report.input_jitter.find(set);
      if (it == report.input_jitter.end() || it->second.empty()) continue;
      const JitterSummary j = Summarise(it->second, r.fusion);
      md << "| " << set << " | " << it->second.size() << " | " << Format(1e3 * j.jitter.trans_m)
         << " | " << Format(j.jitter.global_orient_rad) << " | "
         << Format(j.jitter.articulation_rad) << " | " << Format(1e3 * j.keypoints_m) << " | "
         << Format(1e3 * j.surface_m) << " | "
         << Format(filter::NetworkShare(j.surface_m, r.fusion)) << " |\n";
    }
  }

  md << "\n## Time per sequence\n\n";
  md << "Wall time of the method itself (scoring excluded; for stream and fit_only, the "
        "refiner's construction with each sequence included), over every set, measured on this "
        "run's "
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
  md << "Each target is an inequality on a measured quantity (configs/eval_targets.yaml, "
        "docs/EVAL.md). `margin` is how far the measurement lies past the threshold on the "
        "required side, in the quantity's unit: positive or zero when met, negative when missed. ";
  int met = 0, missed = 0, undecided = 0;
  for (const TargetResult& t : targets) {
    if (!t.met) {
      ++undecided;
    } else if (*t.met) {
      ++met;
    } else {
      ++missed;
    }
  }
  md << met << " met, " << missed << " missed, " << undecided << " undecided.\n\n";
  md << "| target | quantity | measured | required | met | margin | note |\n"
        "|---|---|---|---|---|---|---|\n";
  for (const TargetResult& t : targets) {
    md << "| " << t.target << " | " << t.quantity << " | " << Format(t.measured) << " | " << t.op
       << " " << t.threshold << " | " << (t.met ? (*t.met ? "yes" : "**no**") : "undecided")
       << " | " << Format(t.margin) << " | " << t.note << " |\n";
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
      if (r.missing.empty() && !r.scores.phases.empty()) {
        nlohmann::json& phases = m["phases"];
        for (const auto& [phase, p] : r.scores.phases) {
          phases[phase] = {{"frames", p.mpjpe_mm.count},
                           {"mpjpe_mm", OrNull(p.mpjpe_mm.mean())},
                           {"ciou_pct", OrNull(p.ciou_pct.mean())},
                           {"pen_mm", OrNull(p.pen_mm.mean())}};
        }
      }
      sets[set][method] = m;
      if (r.missing.empty()) {
        timing[set][method] = {{"sequences", r.sequences},
                               {"frames", r.frames},
                               {"run_s", r.run_s},
                               {"score_s", r.score_s},
                               {"statuses", r.statuses},
                               {"fits", r.fits},
                               {"fit_budget_hits", r.fit_budget_hits},
                               {"fit_cpu_guard_hits", r.fit_cpu_guard_hits},
                               {"network_share_mean", OrNull(r.network_share_mean())},
                               {"bounded", r.bounded}};
      }
    }
  }
  out["data_seed"] = report.data_seed ? nlohmann::json(*report.data_seed) : nlohmann::json(nullptr);
  out["model"] = report.model;
  nlohmann::json& jitter = out["input_jitter"];
  jitter = nlohmann::json::object();
  for (const auto& [set, sequences] : report.input_jitter) {
    if (sequences.empty()) continue;
    const JitterSummary j = Summarise(sequences, report.protocol.stream.fusion);
    jitter[set] = {{"sequences", sequences.size()},
                   {"trans_mm", 1e3 * j.jitter.trans_m},
                   {"global_orient_rad", j.jitter.global_orient_rad},
                   {"articulation_rad", j.jitter.articulation_rad},
                   {"keypoints_mm", 1e3 * j.keypoints_m},
                   {"surface_noise_mm", 1e3 * j.surface_m}};
  }

  nlohmann::json& t = out["targets"];
  t = nlohmann::json::array();
  for (const TargetResult& r : targets) {
    t.push_back({{"target", r.target},
                 {"set", r.set},
                 {"method", r.method},
                 {"reference", r.reference},
                 {"metric", r.metric},
                 {"quantity", r.quantity},
                 {"op", r.op},
                 {"threshold", r.threshold},
                 {"measured", OrNull(r.measured)},
                 {"met", r.met ? nlohmann::json(*r.met) : nlohmann::json(nullptr)},
                 {"margin", OrNull(r.margin)},
                 {"note", r.note}});
  }

  const EvalProtocol& p = report.protocol;
  nlohmann::json one_euro = {
      {"grid",
       {{"min_cutoff_hz", p.one_euro_grid.min_cutoffs_hz},
        {"beta", p.one_euro_grid.betas},
        {"articulation_min_cutoff_hz", p.one_euro_grid.articulation_min_cutoffs_hz},
        {"derivative_cutoff_hz", p.one_euro_grid.derivative_cutoff_hz}}},
      {"objective", "val MPJPE (mm)"}};
  const auto choice = [](const OneEuroChoice& c) {
    return nlohmann::json{{"min_cutoff_hz", c.options.min_cutoff_hz},
                          {"beta", c.options.beta},
                          {"articulation_min_cutoff_hz", c.options.articulation_min_cutoff_hz},
                          {"val_mpjpe_mm", OrNull(c.val_mpjpe_mm)},
                          {"source", c.source}};
  };
  for (const auto& [set, c] : p.one_euro) one_euro["chosen"][set] = choice(c);
  one_euro["pooled"] = choice(p.one_euro_pooled);
  one_euro["adaptive"] = choice(p.one_euro_adaptive);
  one_euro["adaptive"]["reference_noise"] = {
      {"trans_m", p.one_euro_adaptation.trans_m},
      {"global_orient_rad", p.one_euro_adaptation.global_orient_rad},
      {"articulation_rad", p.one_euro_adaptation.articulation_rad}};
  const filter::RefinerOptions& r = p.stream;
  const nlohmann::json stream = {
      {"config", p.stream_config},
      {"smooth", r.smooth},
      {"smoothing",
       {{"min_cutoff_hz", r.smoothing.min_cutoff_hz},
        {"beta", r.smoothing.beta},
        {"derivative_cutoff_hz", r.smoothing.derivative_cutoff_hz},
        {"articulation_min_cutoff_hz", r.smoothing.articulation_min_cutoff_hz},
        {"adaptive",
         r.smoothing.adaptation
             ? nlohmann::json{{"trans_m", r.smoothing.adaptation->trans_m},
                              {"global_orient_rad", r.smoothing.adaptation->global_orient_rad},
                              {"articulation_rad", r.smoothing.adaptation->articulation_rad},
                              {"lowest_cutoff_hz", r.smoothing.adaptation->lowest_cutoff_hz},
                              {"highest_cutoff_hz", r.smoothing.adaptation->highest_cutoff_hz},
                              {"window_frames", r.smoothing.adaptation->window_frames}}
             : nlohmann::json(nullptr)}}},
      {"contact_cutoff_scale", r.contact_cutoff_scale},
      {"fusion", r.fusion.enabled ? nlohmann::json{{"network_sigma_m", r.fusion.network_sigma_m},
                                                   {"wrist_lever_m", r.fusion.wrist_lever_m},
                                                   {"finger_lever_m", r.fusion.finger_lever_m}}
                                  : nlohmann::json(nullptr)},
      {"bound", r.bound.enabled ? nlohmann::json{{"floor_m", r.bound.floor_m},
                                                 {"noise_multiple", r.bound.noise_multiple},
                                                 {"wrist_lever_m", r.bound.wrist_lever_m},
                                                 {"finger_lever_m", r.bound.finger_lever_m}}
                                : nlohmann::json(nullptr)},
      {"gate", r.gate.enabled ? nlohmann::json{{"floor_m", r.gate.floor_m},
                                               {"noise_multiple", r.gate.noise_multiple}}
                              : nlohmann::json(nullptr)},
      {"correspondence_gate_m", r.fitter.correspondence_gate_m},
      {"fit_work_budget_rows", r.fitter.work_budget_rows},
      {"fit_cpu_budget_ms", 1e3 * r.fitter.time_budget_s},
      {"fit_max_iterations", r.fitter.full_max_iterations}};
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
                     {"one_euro", one_euro},
                     {"stream", stream}};
  out["timing"] = timing;
  return out;
}

}  // namespace toch::eval
