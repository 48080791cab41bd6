#include "hand_options.h"

#include <optional>
#include <stdexcept>

namespace toch::app {
namespace {

/// The model at `path`, its error prefixed with where the path came from.
HandModel Load(const std::string& path, const std::string& where) {
  try {
    return HandModel::FromFile(path);
  } catch (const HandModelError& e) {
    throw std::runtime_error(where + ": " + e.what() +
                             " (a .tochhand comes from `toch hand import-mano` or "
                             "scripts/import_mano.py; docs/HAND_MODEL.md)");
  }
}

}  // namespace

void AddHandOptions(CLI::App& command, HandPaths& paths, bool with_left) {
  command.add_option("--hand", paths.model,
                     "hand model (.tochhand, e.g. your MANO from `toch hand import-mano`) for "
                     "right hands, and mirrored for left ones (default: config hand.model, else "
                     "the embedded hand)");
  if (with_left) {
    command.add_option("--hand-left", paths.left_model,
                       "the left hand's own model (.tochhand of MANO_LEFT.pkl); without it, left "
                       "hands mirror the right model (default: config hand.left_model)");
  }
}

HandPaths ReadHandSection(ConfigNode& root) {
  HandPaths paths;
  ConfigNode hand = root.Child("hand");
  hand.Get("model", paths.model);
  hand.Get("left_model", paths.left_model);
  hand.RejectUnknownKeys();
  return paths;
}

HandSet LoadHands(const HandPaths& cli, const HandPaths& config) {
  const bool right_from_cli = !cli.model.empty();
  const bool left_from_cli = !cli.left_model.empty();
  const std::string right = right_from_cli ? cli.model : config.model;
  const std::string left = left_from_cli ? cli.left_model : config.left_model;
  if (right.empty() && left.empty()) return HandSet();
  HandModel right_model = right.empty()
                              ? HandModel::Default()
                              : Load(right, right_from_cli ? "--hand" : "hand.model");
  std::optional<HandModel> left_model;
  if (!left.empty()) left_model = Load(left, left_from_cli ? "--hand-left" : "hand.left_model");
  try {
    return HandSet(std::move(right_model), std::move(left_model));
  } catch (const HandModelError& e) {
    throw std::runtime_error(std::string(e.what()) + " (--hand " + right + ", --hand-left " +
                             left + ")");
  }
}

}  // namespace toch::app
