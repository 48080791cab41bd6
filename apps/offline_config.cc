#include "offline_config.h"

#include <filesystem>

#include "service_config.h"

namespace toch::app {

namespace fs = std::filesystem;

namespace {

/// Reads `path`, the first pass from `first_pass_refiner` if given, else as `source` says.
OfflineConfig Load(const std::string& path, FirstPassSource source,
                   const RefinerConfig* first_pass_refiner) {
  OfflineConfig c;
  filter::OfflineOptions& o = c.options;
  // An absent key takes configs/offline.yaml's value, the shipped pipeline's; where that differs
  // from the library's default (the paper's pipeline), it is set here.
  o.denoise = false;
  o.fit.penetration_weight = 5000.0;
  ConfigNode root = ConfigNode::Load(path);

  ConfigNode model = root.Child("model");
  std::string weights = o.weights.string();
  model.Get("weights", weights);
  o.weights = weights;
  model.Get("torch_threads", o.denoiser.num_threads);
  model.RejectUnknownKeys();

  ConfigNode first_pass = root.Child("first_pass");
  std::string first_pass_config = "configs/live.yaml";
  first_pass.Get("config", first_pass_config);
  first_pass.RejectUnknownKeys();
  if (!first_pass_config.empty() && source == FirstPassSource::kNamedConfig) {
    if (!first_pass_refiner && !fs::is_regular_file(first_pass_config)) {
      throw first_pass.Error("config", "names '" + first_pass_config +
                                           "', which does not exist; relative paths are read "
                                           "from the current folder (run from the repository "
                                           "root, where configs/live.yaml ships), and \"\" "
                                           "turns the first pass off");
    }
    const RefinerConfig live =
        first_pass_refiner ? *first_pass_refiner : LoadRefinerOfLiveConfig(first_pass_config);
    filter::FirstPassOptions& f = o.first_pass.emplace();
    f.refiner = live.options;
    f.num_points = live.num_points;
    f.sample_seed = live.sample_seed;
    if (f.refiner.lookahead != 0) {
      throw first_pass.Error("config", "names '" + first_pass_config +
                                           "', whose refiner.lookahead is not 0: the first pass "
                                           "is the causal refiner");
    }
  }

  ConfigNode denoiser = root.Child("denoiser");
  denoiser.Get("enabled", o.denoise);
  denoiser.Get("window", o.window);
  denoiser.Get("stride", o.stride);
  std::string blend(filter::WindowBlendName(o.blend));
  denoiser.Get("blend", blend);
  const std::optional<filter::WindowBlend> parsed = filter::ParseWindowBlend(blend);
  if (!parsed) throw denoiser.Error("blend", "must be most_central or average");
  o.blend = *parsed;
  denoiser.Get("max_queries", o.denoiser.max_queries);
  denoiser.Get("seed", o.denoiser.seed);
  denoiser.RejectUnknownKeys();

  ConfigNode sampling = root.Child("sampling");
  sampling.Get("num_points", c.num_points);
  sampling.Get("seed", c.sample_seed);
  sampling.RejectUnknownKeys();
  if (c.num_points <= 0) throw sampling.Error("num_points", "must be positive");

  ConfigNode field = root.Child("field");
  field.Get("max_distance_m", o.field.max_distance);
  field.RejectUnknownKeys();

  ConfigNode fit = root.Child("fit");
  filter::SequenceFitOptions& f = o.fit;
  fit.Get("contact_threshold", f.contact_threshold);
  fit.Get("max_correspondences", f.max_correspondences);
  fit.Get("correspondence_weight", f.correspondence_weight);
  fit.Get("prior_pose_weight", f.prior_pose_weight);
  fit.Get("prior_trans_weight", f.prior_trans_weight);
  fit.Get("smoothness_weight", f.smoothness_weight);
  fit.Get("acceleration_weight", f.acceleration_weight);
  fit.Get("shape_weight", f.shape_weight);
  fit.Get("prior_shape_weight", f.prior_shape_weight);
  fit.Get("pose_norm_weight", f.pose_norm_weight);
  fit.Get("optimize_shape", f.optimize_shape);
  fit.Get("penetration_weight", f.penetration_weight);
  fit.Get("penetration_margin_m", f.penetration_margin_m);
  fit.Get("window", f.window);
  fit.Get("stride", f.stride);
  fit.Get("rigid_max_iterations", f.rigid_max_iterations);
  fit.Get("full_max_iterations", f.full_max_iterations);
  fit.Get("max_deviation_m", f.max_deviation_m);
  fit.Get("function_tolerance", f.function_tolerance);
  fit.Get("parameter_tolerance", f.parameter_tolerance);
  fit.Get("num_threads", f.num_threads);
  fit.RejectUnknownKeys();

  ConfigNode transfer = root.Child("transfer");
  transfer.Get("stream", c.transfer_stream);
  if (c.transfer_stream != "clean" && c.transfer_stream != "noisy") {
    throw transfer.Error("stream", "must be clean or noisy");
  }
  transfer.Get("penetration_weight", c.transfer_penetration_weight);
  if (!(c.transfer_penetration_weight >= 0.0)) {
    throw transfer.Error("penetration_weight", "must be >= 0");
  }
  transfer.RejectUnknownKeys();
  c.hand = ReadHandSection(root);

  root.RejectUnknownKeys();
  if (Status s = o.Validate(); !s.ok()) throw ConfigError(path + ": " + s.message());
  return c;
}

}  // namespace

OfflineConfig LoadOfflineConfig(const std::string& path, FirstPassSource source) {
  return Load(path, source, nullptr);
}

OfflineConfig LoadOfflineConfig(const std::string& path, const RefinerConfig& first_pass) {
  return Load(path, FirstPassSource::kNamedConfig, &first_pass);
}

}  // namespace toch::app
