#pragma once

/// The offline pipeline's YAML config (configs/offline.yaml), shared by `toch refine-offline`,
/// `toch transfer` and `toch eval`: the keys of `model`, `first_pass`, `denoiser`, `sampling`,
/// `field`, `fit`, `transfer` and `hand`, each documented in configs/offline.yaml. An absent key
/// takes the value that file shows.

#include <cstdint>
#include <string>

#include "config.h"
#include "hand_options.h"
#include "refiner_config.h"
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
  double transfer_penetration_weight = 1000.0;
  /// The `hand` section: the models hands are posed with.
  HandPaths hand;
};

/// Where the first pass's refiner comes from.
enum class FirstPassSource {
  /// The live config that `first_pass.config` names (`""`: no first pass).
  kNamedConfig,
  /// None, and the named config is not read: `toch transfer`, which refines against another
  /// object and has no first pass.
  kNone,
};

/// Reads `path`; relative paths are taken from the working directory. The first pass comes from
/// `source`. Throws `ConfigError`.
OfflineConfig LoadOfflineConfig(const std::string& path,
                                FirstPassSource source = FirstPassSource::kNamedConfig);

/// As above, but the first pass runs `first_pass` instead of the refiner the config names
/// (`toch eval` gives its own `stream.config`'s, so that `offline` refines what `stream` scores);
/// `first_pass.config: ""` still runs none.
OfflineConfig LoadOfflineConfig(const std::string& path, const RefinerConfig& first_pass);

}  // namespace toch::app
