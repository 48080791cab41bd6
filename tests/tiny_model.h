#pragma once

/// An untrained tiny TOCH model for the tests whose plumbing does not depend on the quality of the
/// weights (the refiner, the evaluation).

#include <filesystem>
#include <string>

#include "toch/filter/training.h"

namespace toch::testing {

/// The options of a tiny model on one thread, its parameters seeded with `seed`, on the hand
/// whose stored fingerprint is `hand_fingerprint` (network_hand.h; empty: the embedded hand).
inline filter::TrainOptions TinyTrainOptions(filter::NetworkVariant variant, uint64_t seed,
                                             const std::string& hand_fingerprint = "") {
  filter::TrainOptions o;
  o.network.variant = variant;
  o.network.encoder_widths = {8, 16};
  o.network.encoder_gru_hidden = 16;
  o.network.latent_dim = 8;
  o.network.decoder_gru_hidden = 16;
  o.network.decoder_widths = {16, 8};
  o.network.head_width = 8;
  o.network.encoder_points = 64;
  o.network.query_points = 96;
  o.batch.time_reversal_probability = 0.0;
  o.num_threads = 1;
  o.seed = seed;
  o.network.hand_fingerprint = hand_fingerprint;
  return o;
}

/// Writes (once) and returns `dir/<prefix>_<variant>.pt`, the untrained tiny model of
/// `TinyTrainOptions(variant, seed, hand_fingerprint)`.
inline std::filesystem::path TinyWeights(const std::filesystem::path& dir,
                                         const std::string& prefix, filter::NetworkVariant variant,
                                         uint64_t seed, const std::string& hand_fingerprint = "") {
  const std::filesystem::path path =
      dir / (prefix + "_" + std::string(filter::NetworkVariantName(variant)) + ".pt");
  if (std::filesystem::exists(path)) return path;
  filter::Trainer(TinyTrainOptions(variant, seed, hand_fingerprint)).SaveWeights(path);
  return path;
}

}  // namespace toch::testing
