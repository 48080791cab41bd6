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

}  // namespace toch::app
