// The training loss (training.h) on hand-made tensors. The loss is internal to the filter: this
// test reads its private header and LibTorch.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "network_module.h"
#include "toch/filter/training.h"

namespace toch::filter {
namespace {

TEST(LossTest, TermsMatchTheirFormulas) {
  // One frame of four queries, the last without a correspondence. Each prediction's `y` and `d`
  // are off by a different amount; every logit is 0 (probability 1/2).
  const std::vector<float> d = {0.0f, 0.01f, 0.05f, 0.0f};
  const std::vector<float> c = {1, 1, 1, 0};
  const std::vector<float> y_error = {0.001f, 0.004f, 0.02f, 0.03f};
  const std::vector<float> d_error = {0.001f, -0.002f, 0.01f, 0.02f};
  const int q = static_cast<int>(d.size());
  internal::Targets targets;
  targets.c = torch::tensor(c).view({1, q});
  targets.d = torch::tensor(d).view({1, q});
  targets.y = torch::zeros({1, q, 3});
  targets.valid = torch::ones({1, q});
  internal::DecoderOutput out;
  out.logit = torch::zeros({1, q});
  out.d = targets.d + torch::tensor(d_error).view({1, q});
  out.y = torch::zeros({1, q, 3});
  for (int j = 0; j < q; ++j) out.y[0][j][1] = y_error[j];

  LossOptions options;
  options.positive_weight = 2.0;
  options.d_scale = 300.0;
  const std::vector<float> w = DistanceWeights(d, c, options.d_scale);
  double bce = 0.0, y = 0.0, d_term = 0.0, n = 0.0;
  for (int j = 0; j < q; ++j) {
    bce += (c[j] ? options.positive_weight : 1.0) * std::log(2.0);
    y += c[j] * static_cast<double>(y_error[j]) * y_error[j];
    const double e = options.d_scale * d_error[j];
    d_term += w[j] * e * e;
    n += c[j];
  }
  bce /= q;
  y /= 3.0 * n;
  d_term /= n;

  torch::Tensor total;
  const LossTerms terms = internal::ComputeLoss(out, targets, options, &total);
  EXPECT_NEAR(terms.bce, bce, 1e-6);
  EXPECT_NEAR(terms.y, y, 1e-9);
  EXPECT_NEAR(terms.d, d_term, 1e-6);
  EXPECT_NEAR(terms.total, bce + options.y_weight * y + options.d_weight * d_term, 1e-5);
  EXPECT_NEAR(total.item<double>(), terms.total, 1e-6);
  // The query without a correspondence adds to the BCE only: its large `y` and `d` errors count
  // for nothing.
  out.y[0][3][1] = 1.0f;
  out.d[0][3] = 1.0f;
  const LossTerms moved = internal::ComputeLoss(out, targets, options, nullptr);
  EXPECT_DOUBLE_EQ(moved.y, terms.y);
  EXPECT_DOUBLE_EQ(moved.d, terms.d);
}

}  // namespace
}  // namespace toch::filter
