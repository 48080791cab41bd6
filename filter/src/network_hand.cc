#include "toch/filter/network_hand.h"

#include <stdexcept>

namespace toch::filter {

std::string StoredHandFingerprint(const HandModel& model) {
  const std::string fingerprint = TemplateFingerprint(model);
  return fingerprint == TemplateFingerprint(HandModel::Default()) ? std::string() : fingerprint;
}

namespace {

/// The model of the embedded hand or `hands` that `network` was trained on, if any.
const HandModel* TrainedOn(const NetworkOptions& network, const HandModel& model,
                           const HandSet& hands) {
  for (const HandModel* candidate :
       {&model, &HandModel::Default(), &hands.right(), &hands.For(Side::kLeft)}) {
    if (StoredHandFingerprint(*candidate) == network.hand_fingerprint) return candidate;
  }
  return nullptr;
}

[[noreturn]] void ThrowForeignWeights(const NetworkOptions& network, const HandModel& model) {
  throw std::invalid_argument(
      "the weights were trained on the hand model " + network.hand_fingerprint +
      ", which is neither the embedded hand nor the one given (" + TemplateFingerprint(model) +
      ", --hand / hand.model). Pass the .tochhand the weights were trained with, weights trained "
      "on this hand (`toch train --hand`), or the shipped weights, which serve any hand model");
}

}  // namespace

void CheckWeightsServe(const NetworkOptions& network, const HandSet& hands) {
  if (TrainedOn(network, hands.right(), hands) == nullptr) {
    ThrowForeignWeights(network, hands.right());
  }
}

TemplateMap NetworkTemplateMap(const RayDevice& device, const NetworkOptions& network,
                               const HandModel& model, const HandSet& hands) {
  const HandModel* trained_on = TrainedOn(network, model, hands);
  if (trained_on == nullptr) ThrowForeignWeights(network, model);
  return TemplateMap(device, model, *trained_on);
}

void CarryToNetwork(const TemplateMap& map, TochField& field) {
  if (map.identity()) return;
  for (int i = 0; i < field.size(); ++i) {
    if (field.c[i]) field.y.row(i) = map.Forward(Vec3f(field.y.row(i).transpose())).transpose();
  }
}

void CarryFromNetwork(const TemplateMap& map, float min_probability, DenoisedField& field) {
  if (map.identity()) return;
  for (int i = 0; i < field.size(); ++i) {
    if (field.c_prob(i) >= min_probability && field.c_prob(i) > 0.0f) {
      field.y.row(i) = map.Backward(Vec3f(field.y.row(i).transpose())).transpose();
    }
  }
}

}  // namespace toch::filter
