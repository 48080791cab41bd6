#pragma once

/// The hand model options of every command that poses a hand:
///
///   --hand FILE.tochhand        the right hand's model        (config key `hand.model`)
///   --hand-left FILE.tochhand   the left hand's own model     (config key `hand.left_model`)
///
/// The command line wins over the config. Without either, the embedded default hand poses both
/// sides; without a left model, left hands mirror the right one (hand_set.h). Relative paths are
/// read from the working directory.

#include <CLI/CLI.hpp>

#include <string>

#include "config.h"
#include "toch/core/hand_set.h"

namespace toch::app {

struct HandPaths {
  std::string model;
  std::string left_model;
};

/// Adds `--hand` (and, with `with_left`, `--hand-left`) to `command`, filling `paths`.
void AddHandOptions(CLI::App& command, HandPaths& paths, bool with_left = true);

/// Reads the optional `hand` section of a config (`model`, `left_model`). Throws `ConfigError`.
HandPaths ReadHandSection(ConfigNode& root);

/// The models of `cli`, or of `config` where `cli` names none. Throws `std::runtime_error` naming
/// the file and where it was given when a model cannot be read.
HandSet LoadHands(const HandPaths& cli, const HandPaths& config = {});

}  // namespace toch::app
