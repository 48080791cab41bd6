#pragma once

/// The hand models a command poses its hands with: one for each side.
///
/// MANO ships a right and a left model, and MPI's left model is not the mirror of its right one
/// (their shape blend shapes differ). A `HandSet` holds the right model and, when the user has
/// one, the left model: a left hand is posed with the left model when there is one, and by
/// mirroring the right model otherwise (hand_model.h). The default set is the embedded hand for
/// both sides.
///
/// Every command that poses a hand takes its set from `--hand FILE.tochhand` and
/// `--hand-left FILE.tochhand` (or the config keys `hand.model` and `hand.left_model`).
///
/// Copies share the models; a set is immutable and thread-safe.

#include <memory>
#include <optional>

#include "toch/core/hand_model.h"

namespace toch {

class HandSet {
 public:
  /// The embedded default hand for both sides.
  HandSet();
  /// `right` for right hands and, mirrored, for left hands: one model serves both sides (a
  /// left file's model then serves right hands mirrored, hand_model.h).
  HandSet(const HandModel& right);  // NOLINT(google-explicit-constructor): a model is a set.
  /// `right` for right hands, `left` (when given) for left hands. Throws `HandModelError` when
  /// `right` describes a left hand or `left` a right one (`HandModel::native_side`).
  HandSet(HandModel right, std::optional<HandModel> left);

  /// The model that poses a hand of `side`.
  const HandModel& For(Side side) const;
  const HandModel& right() const { return *right_; }
  /// Whether left hands have a model of their own (else they mirror the right one).
  bool has_left_model() const { return left_ != nullptr; }

 private:
  std::shared_ptr<const HandModel> right_;
  std::shared_ptr<const HandModel> left_;
};

}  // namespace toch
