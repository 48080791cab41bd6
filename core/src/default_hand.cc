#include "embedded_hand.h"
#include "toch/core/hand_model.h"

namespace toch {

const HandModel& HandModel::Default() {
  static const HandModel model = FromBytes(
      std::vector<unsigned char>(kEmbeddedHandModel, kEmbeddedHandModel + kEmbeddedHandModelSize),
      "the embedded default hand");
  return model;
}

}  // namespace toch
