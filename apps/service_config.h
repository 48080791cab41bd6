#pragma once

/// The service's sections of a YAML config (configs/live.yaml): `input`, `output`,
/// `stats_interval_s` and `service`, each documented in configs/live.yaml.

#include "config.h"
#include "refiner_config.h"
#include "toch/service/refine_service.h"

namespace toch::app {

/// Reads the sections from `root`; the in-band objects' samples follow `refiner`'s. Throws
/// `ConfigError`.
service::ServiceOptions LoadServiceOptions(ConfigNode& root, const RefinerConfig& refiner);

/// The refiner's sections of the live config at `path` (configs/live.yaml), for a command that
/// runs the refiner without the service (`toch eval`, the offline first pass). The service's
/// sections are read too, and unused, so that a misspelt key is still refused. Throws
/// `ConfigError`.
RefinerConfig LoadRefinerOfLiveConfig(const std::string& path);

}  // namespace toch::app
