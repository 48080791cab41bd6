#pragma once

/// Which hand model a denoiser's `y` lives on, and how a stream posed with another reaches it.
///
/// A TOCH field's `y` is a point on a canonical template, so weights belong to the hand model
/// they were trained on; they record it as `NetworkOptions::hand_fingerprint` (empty for the
/// embedded default). A stream posed with the model the weights were trained on needs nothing.
/// One posed with another model is served through a `TemplateMap` onto the embedded default, when
/// the weights were trained on it (the shipped weights). docs/HAND_MODEL.md measures what that
/// costs against weights trained on the user's own hand.

#include <string>

#include "toch/core/hand_model.h"
#include "toch/core/hand_set.h"
#include "toch/core/raycast.h"
#include "toch/core/template_map.h"
#include "toch/core/field.h"
#include "toch/filter/denoiser.h"
#include "toch/filter/network.h"

namespace toch::filter {

/// What training stores as `NetworkOptions::hand_fingerprint` for a network trained on `model`:
/// empty for the embedded default (so that weights from before the key stay interchangeable),
/// `TemplateFingerprint(model)` otherwise.
std::string StoredHandFingerprint(const HandModel& model);

/// Throws `std::invalid_argument`, naming the fingerprints and the fix, unless `network` was
/// trained on the embedded hand or on one of `hands`' models: the check a service makes before it
/// takes its first frame.
void CheckWeightsServe(const NetworkOptions& network, const HandSet& hands);

/// The map from `model`'s template (a model of `hands`) to the template of the hand `network`
/// was trained on, which is the embedded default or one of `hands`' models: the identity when it
/// is `model` itself. Throws `std::invalid_argument`, naming the fingerprints and the fix, when
/// the weights were trained on another hand.
TemplateMap NetworkTemplateMap(const RayDevice& device, const NetworkOptions& network,
                               const HandModel& model, const HandSet& hands);

/// A field computed on the stream's template, its `y` carried onto the network's where `c = 1`.
void CarryToNetwork(const TemplateMap& map, TochField& field);

/// A denoised field, its `y` carried back onto the stream's template where `c_prob` is at least
/// `min_probability` (the other points keep the network's `y`: nothing reads them).
void CarryFromNetwork(const TemplateMap& map, float min_probability, DenoisedField& field);

}  // namespace toch::filter
