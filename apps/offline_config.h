#pragma once

/// The offline pipeline's YAML config (configs/offline.yaml), shared by `toch refine-offline` and
/// `toch transfer`: the keys of `model`, `denoiser`, `sampling`, `field`, `fit`, `transfer` and `hand`,
/// each documented in configs/offline.yaml.

#include <cstdint>
#include <string>

#include "config.h"
#include "hand_options.h"
#include "toch/filter/offline.h"

namespace toch::app {

struct OfflineConfig {
  filter::OfflineOptions options;
  /// Object samples the fields are computed at, drawn once per object with `sample_seed`.
  int num_points = 2000;
  std::uint64_t sample_seed = 0;
  /// `toch transfer`: the source stream whose fields are encoded, "clean" or "noisy".
  std::string transfer_stream = "clean";
  /// `toch transfer`: the fit's penetration weight (replaces `fit.penetration_weight`).
  double transfer_penetration_weight = 100.0;
  /// The `hand` section: the models hands are posed with.
  HandPaths hand;
};

/// Reads `path`; relative paths are taken from the working directory. Throws `ConfigError`.
OfflineConfig LoadOfflineConfig(const std::string& path);

}  // namespace toch::app
