#pragma once

/// Hand models that the tests build themselves from the embedded hand (never MANO's data).

#include <Eigen/Core>

#include <string>

#include "toch/core/hand_model.h"

namespace toch::testing {

/// The embedded hand with another shape and its wrist off the origin (as MANO's is), but the same
/// topology: vertex `v` of one corresponds to vertex `v` of the other.
inline HandModel ReshapedHand() {
  HandModelData d = HandModel::Default().data();
  Eigen::VectorXd betas(kNumBetas);
  betas << 1.5, -1.0, 1.0, 0.5, 1.5, 1.0, -1.0, 0.5, 1.0, 0.5;
  const Eigen::VectorXd offset = d.shapedirs * betas;
  for (int v = 0; v < d.v_template.rows(); ++v) {
    d.v_template.row(v) += offset.segment<3>(3 * v).cast<float>().transpose() +
                           Eigen::RowVector3f(0.0957f, 0.0064f, 0.0062f);
  }
  return HandModel(std::move(d), "reshaped embedded hand");
}

}  // namespace toch::testing
