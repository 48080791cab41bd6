// The training loss (training.h) on hand-made tensors. The loss is internal to the filter: this
// test reads its private header and LibTorch.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <vector>

#include "network_module.h"
#include "toch/filter/training.h"

namespace toch::filter {
namespace {

TEST(LossTest, WeighsYByDistanceOnlyWhenAsked) {
  // One frame of four queries, the last without a correspondence; each prediction's `y` is off by
  // a different amount, and its `d` by 1 mm.
  const std::vector<float> d = {0.0f, 0.01f, 0.05f, 0.0f};
  const std::vector<float> c = {1, 1, 1, 0};
  const std::vector<float> y_error = {0.001f, 0.004f, 0.02f, 0.03f};
  const int q = static_cast<int>(d.size());
  internal::Targets targets;
  targets.c = torch::tensor(c).view({1, q});
  targets.d = torch::tensor(d).view({1, q});
  targets.y = torch::zeros({1, q, 3});
  targets.valid = torch::ones({1, q});
  internal::DecoderOutput out;
  out.logit = torch::zeros({1, q});
  out.d = targets.d + 0.001f;
  out.y = torch::zeros({1, q, 3});
  for (int j = 0; j < q; ++j) out.y[0][j][1] = y_error[j];

  LossOptions options;
  options.d_scale = 300.0;
  const std::vector<float> w = DistanceWeights(d, c, options.d_scale);
  double plain = 0.0, weighted = 0.0;
  for (int j = 0; j < q; ++j) {
    const double e2 = static_cast<double>(y_error[j]) * y_error[j];
    plain += c[j] * e2;
    weighted += w[j] * e2;
  }
  const double n = 3.0;  // Queries in correspondence.
  const LossTerms off = internal::ComputeLoss(out, targets, options, nullptr);
  options.y_distance_weighted = true;
  const LossTerms on = internal::ComputeLoss(out, targets, options, nullptr);
  EXPECT_NEAR(off.y, plain / (3.0 * n), 1e-9);
  EXPECT_NEAR(on.y, weighted / (3.0 * n), 1e-9);
  // The query at 5 cm carries most of the error and almost none of the weight.
  EXPECT_LT(on.y, 0.1 * off.y);
  EXPECT_DOUBLE_EQ(on.d, off.d);
  EXPECT_DOUBLE_EQ(on.bce, off.bce);
  EXPECT_NEAR(on.total - off.total, options.y_weight * (on.y - off.y), 1e-6);
}

}  // namespace
}  // namespace toch::filter
