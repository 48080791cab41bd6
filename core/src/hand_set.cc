#include "toch/core/hand_set.h"

#include <utility>

namespace toch {

HandSet::HandSet() : HandSet(HandModel::Default()) {}

namespace {

/// The embedded default is a static that outlives everything: it is shared, not copied.
std::shared_ptr<const HandModel> Share(const HandModel& model) {
  if (&model == &HandModel::Default()) {
    return std::shared_ptr<const HandModel>(std::shared_ptr<const HandModel>(), &model);
  }
  return std::make_shared<const HandModel>(model);
}

}  // namespace

HandSet::HandSet(const HandModel& right) : right_(Share(right)) {}

HandSet::HandSet(HandModel right, std::optional<HandModel> left) {
  if (right.native_side() != Side::kRight) {
    throw HandModelError("the right hand's model describes a left hand (its file's side record): "
                         "give it as the left hand's model");
  }
  if (left && left->native_side() != Side::kLeft) {
    throw HandModelError("the left hand's model describes a right hand: give it as the right "
                         "hand's model (a right model serves left hands mirrored)");
  }
  right_ = std::make_shared<const HandModel>(std::move(right));
  if (left) left_ = std::make_shared<const HandModel>(std::move(*left));
}

const HandModel& HandSet::For(Side side) const {
  return side == Side::kLeft && left_ ? *left_ : *right_;
}

}  // namespace toch
