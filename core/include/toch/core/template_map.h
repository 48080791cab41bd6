#pragma once

/// Points on one hand model's canonical template carried onto another's: how a network trained
/// on one hand serves a user's other hand model.
///
/// A TOCH field's `y` is a point on a canonical template (the right hand at rest, zero shape), so
/// a denoiser's `y` lives on the template of the hand it was trained on. To serve a stream posed
/// with another model, the refiner carries the observed `y` onto the network's template and the
/// denoised `y` back (refiner.h, offline.h).
///
/// **The correspondence.** Built once per pair of models, in both directions:
///  1. *Aligned by the joints.* Each rest vertex of the source template is carried by the bones
///     that skin it: bone `k` (joint `k` to its child joint, or to its digit's tip for a distal
///     joint) maps onto the target's bone `k` by the rotation that turns one bone direction into
///     the other after the global alignment, and the scale of their lengths; the wrist bone uses
///     the global similarity transform of the 21 rest keypoints (Umeyama). The images are blended
///     with the vertex's skinning weights, so fingers of other lengths land on the right phalanx.
///  2. *Closest points on the surface.* The aligned vertex goes to the closest point of the
///     target's template surface.
/// A point `y` is then mapped by its closest point on the source template (a triangle and its
/// barycentric coordinates) and the same barycentric blend of the three vertices' images.
///
/// **Identity.** Two models with the same canonical template (`TemplateFingerprint` equal) map by
/// identity, exactly.
///
/// Units: metres, in each model's canonical frame. Both models are right hands (a left model's
/// right form; hand_model.h). Thread-safe once built.

#include <memory>
#include <string>

#include "toch/core/hand_model.h"
#include "toch/core/raycast.h"
#include "toch/core/types.h"

namespace toch {

/// A short stable identifier of a model's canonical template (its rest vertices, triangles and
/// kinematic tree), e.g. `"fnv1a64:0123456789abcdef"`: weights record the hand they were trained
/// on with it.
std::string TemplateFingerprint(const HandModel& model);

class TemplateMap {
 public:
  /// Builds the correspondence between `from` and `to` (identity when their fingerprints agree).
  /// The map keeps copies of what it needs; the models may go away.
  TemplateMap(const RayDevice& device, const HandModel& from, const HandModel& to);
  ~TemplateMap();
  TemplateMap(TemplateMap&&) noexcept;
  TemplateMap& operator=(TemplateMap&&) noexcept;

  /// Whether the two templates are the same (every map is the identity).
  bool identity() const { return impl_ == nullptr; }

  /// `N x 3` points on (or within millimetres of) `from`'s template, carried onto `to`'s.
  Points3f Forward(const Points3f& on_from) const;
  /// `N x 3` points on `to`'s template, carried back onto `from`'s.
  Points3f Backward(const Points3f& on_to) const;
  /// One point each way. A point that is not finite maps to NaN.
  Vec3f Forward(const Vec3f& on_from) const;
  Vec3f Backward(const Vec3f& on_to) const;

  /// RMS distance, metres, between the vertices of `from` carried to `to` and back, and where
  /// they started: how far the two surfaces disagree (0 for the identity).
  double round_trip_rms_m() const { return round_trip_rms_m_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  double round_trip_rms_m_ = 0.0;
};

}  // namespace toch
