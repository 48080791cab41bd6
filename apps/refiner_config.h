#pragma once

/// The refiner's section of a YAML config (configs/live.yaml): the keys of `model`, `refiner`,
/// `field`, `fitter`, `objects` and `hand`, each documented in configs/live.yaml.

#include <map>
#include <string>

#include "config.h"
#include "hand_options.h"
#include "toch/filter/refiner.h"

namespace toch::app {

struct RefinerConfig {
  filter::RefinerOptions options;
  /// Object samples per frame, drawn once per object.
  int num_points = 2000;
  std::uint64_t sample_seed = 0;
  /// Objects registered at start-up: id -> mesh path.
  std::map<std::string, std::string> objects;
  /// The `hand` section: the models hands are posed with.
  HandPaths hand;
};

/// Sets the One Euro keys present in `node` (`min_cutoff_hz`, `beta`, `derivative_cutoff_hz`,
/// `articulation_min_cutoff_hz`, and the `adaptive` block: present and not `enabled: false`,
/// the cut-offs adapt to the stream's jitter), as the refiner's `smoothing` block names them.
void ReadOneEuroKeys(ConfigNode& node, filter::OneEuroOptions& options);

/// Sets the keys present in `node` of an adaptation's reference noise (`trans_m`,
/// `global_orient_rad`, `articulation_rad`), bounds (`lowest_cutoff_hz`, `highest_cutoff_hz`) and
/// `window_frames`.
void ReadNoiseAdaptationKeys(ConfigNode& node, filter::OneEuroOptions::NoiseAdaptation& a);

/// Reads the sections from `root`; relative paths are taken from the working directory. Throws
/// `ConfigError`.
RefinerConfig LoadRefinerConfig(ConfigNode& root, const std::string& origin);

}  // namespace toch::app
