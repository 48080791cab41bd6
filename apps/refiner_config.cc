#include "refiner_config.h"

namespace toch::app {

void ReadOneEuroKeys(ConfigNode& node, filter::OneEuroOptions& options) {
  node.Get("min_cutoff_hz", options.min_cutoff_hz);
  node.Get("beta", options.beta);
  node.Get("derivative_cutoff_hz", options.derivative_cutoff_hz);
  node.Get("articulation_min_cutoff_hz", options.articulation_min_cutoff_hz);
  if (!node.Has("adaptive")) return;
  ConfigNode adaptive = node.Child("adaptive");
  bool enabled = true;
  adaptive.Get("enabled", enabled);
  filter::OneEuroOptions::NoiseAdaptation a;
  ReadNoiseAdaptationKeys(adaptive, a);
  adaptive.RejectUnknownKeys();
  options.adaptation.reset();
  if (enabled) options.adaptation = a;
}

void ReadNoiseAdaptationKeys(ConfigNode& node, filter::OneEuroOptions::NoiseAdaptation& a) {
  node.Get("trans_m", a.trans_m);
  node.Get("global_orient_rad", a.global_orient_rad);
  node.Get("articulation_rad", a.articulation_rad);
  node.Get("lowest_cutoff_hz", a.lowest_cutoff_hz);
  node.Get("highest_cutoff_hz", a.highest_cutoff_hz);
  node.Get("window_frames", a.window_frames);
}

RefinerConfig LoadRefinerConfig(ConfigNode& root, const std::string& origin) {
  RefinerConfig c;
  filter::RefinerOptions& o = c.options;

  ConfigNode model = root.Child("model");
  std::string streaming, offline;
  model.Get("streaming", streaming);
  model.Get("offline", offline);
  model.RejectUnknownKeys();
  o.streaming_weights = streaming;
  o.offline_weights = offline;

  ConfigNode refiner = root.Child("refiner");
  refiner.Get("window", o.window);
  refiner.Get("warmup_frames", o.warmup_frames);
  refiner.Get("lookahead", o.lookahead);
  double max_gap_ms = 1e-6 * static_cast<double>(o.max_gap_ns);
  refiner.Get("max_gap_ms", max_gap_ms);
  o.max_gap_ns = static_cast<std::int64_t>(max_gap_ms * 1e6);
  refiner.Get("contact_threshold", o.contact_threshold);
  refiner.Get("num_points", c.num_points);
  refiner.Get("sample_seed", c.sample_seed);
  refiner.Get("torch_threads", o.denoiser.num_threads);
  refiner.RejectUnknownKeys();
  if (c.num_points <= 0) throw refiner.Error("num_points", "must be positive");

  ConfigNode smoothing = root.Child("smoothing");
  smoothing.Get("enabled", o.smooth);
  smoothing.Get("contact_cutoff_scale", o.contact_cutoff_scale);
  ReadOneEuroKeys(smoothing, o.smoothing);
  {
    ConfigNode free_hand = smoothing.Child("free_hand");
    ReadOneEuroKeys(free_hand, o.free_hand_smoothing);
    free_hand.RejectUnknownKeys();
  }
  smoothing.RejectUnknownKeys();

  ConfigNode fusion = root.Child("fusion");
  fusion.Get("enabled", o.fusion.enabled);
  fusion.Get("network_sigma_m", o.fusion.network_sigma_m);
  fusion.Get("wrist_lever_m", o.fusion.wrist_lever_m);
  fusion.Get("finger_lever_m", o.fusion.finger_lever_m);
  fusion.RejectUnknownKeys();

  ConfigNode bound = root.Child("bound");
  bound.Get("enabled", o.bound.enabled);
  bound.Get("floor_m", o.bound.floor_m);
  bound.Get("noise_multiple", o.bound.noise_multiple);
  bound.Get("wrist_lever_m", o.bound.wrist_lever_m);
  bound.Get("finger_lever_m", o.bound.finger_lever_m);
  bound.RejectUnknownKeys();

  ConfigNode gate = root.Child("gate");
  gate.Get("enabled", o.gate.enabled);
  gate.Get("floor_m", o.gate.floor_m);
  gate.Get("noise_multiple", o.gate.noise_multiple);
  gate.RejectUnknownKeys();

  ConfigNode field = root.Child("field");
  field.Get("max_distance_m", o.field.max_distance);
  field.RejectUnknownKeys();

  ConfigNode fitter = root.Child("fitter");
  FitterOptions& f = o.fitter;
  fitter.Get("contact_threshold", f.contact_threshold);
  fitter.Get("correspondence_weight", f.correspondence_weight);
  fitter.Get("max_correspondences", f.max_correspondences);
  fitter.Get("correspondence_falloff_m", f.correspondence_falloff_m);
  fitter.Get("rigid_stage_when_warm", f.rigid_stage_when_warm);
  fitter.Get("prior_pose_weight", f.prior_pose_weight);
  fitter.Get("prior_trans_weight", f.prior_trans_weight);
  fitter.Get("smoothness_weight", f.smoothness_weight);
  fitter.Get("acceleration_weight", f.acceleration_weight);
  fitter.Get("shape_weight", f.shape_weight);
  fitter.Get("prior_shape_weight", f.prior_shape_weight);
  fitter.Get("pose_norm_weight", f.pose_norm_weight);
  fitter.Get("optimize_shape", f.optimize_shape);
  fitter.Get("penetration_weight", f.penetration_weight);
  fitter.Get("penetration_margin_m", f.penetration_margin_m);
  fitter.Get("near_surface_m", f.near_surface_m);
  fitter.Get("near_surface_scale", f.near_surface_scale);
  fitter.Get("correspondence_gate_m", f.correspondence_gate_m);
  fitter.Get("rigid_max_iterations", f.rigid_max_iterations);
  fitter.Get("full_max_iterations", f.full_max_iterations);
  fitter.Get("work_budget_rows", f.work_budget_rows);
  double budget_ms = 1e3 * f.time_budget_s;
  fitter.Get("time_budget_ms", budget_ms);
  f.time_budget_s = 1e-3 * budget_ms;
  fitter.Get("max_deviation_m", f.max_deviation_m);
  fitter.Get("function_tolerance", f.function_tolerance);
  fitter.Get("parameter_tolerance", f.parameter_tolerance);
  fitter.Get("initial_trust_region_radius", f.initial_trust_region_radius);
  fitter.RejectUnknownKeys();

  ConfigNode observation = root.Child("observation");
  KeypointFitterOptions& k = o.observation;
  observation.Get("keypoint_sigma_m", k.keypoint_sigma_m);
  observation.Get("temporal_sigma_rad", k.temporal_sigma_rad);
  observation.Get("rest_sigma_rad", k.rest_sigma_rad);
  observation.Get("shape_sigma", k.shape_sigma);
  observation.Get("shape_frames", k.shape_frames);
  observation.Get("limit_sigma_rad", k.limit_sigma_rad);
  observation.Get("off_axis_sigma_rad", k.off_axis_sigma_rad);
  observation.Get("articulation_bound_rad", k.articulation_bound_rad);
  observation.Get("first_max_iterations", k.first_max_iterations);
  observation.Get("warm_max_iterations", k.warm_max_iterations);
  observation.RejectUnknownKeys();

  root.Get("objects", c.objects);
  c.hand = ReadHandSection(root);
  if (Status s = o.Validate(); !s.ok()) throw ConfigError(origin + ": " + s.message());
  return c;
}

}  // namespace toch::app
