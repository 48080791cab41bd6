// The input field's trace (filter/src/field_trace.h), against its definition summed directly.

#include "field_trace.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace toch::filter::internal {
namespace {

constexpr int kPoints = 7;
constexpr int kFrames = 9;
constexpr float kDecay = 0.7f;
constexpr float kTolerance = 1e-5f;

/// Random fields: each point has a correspondence with probability 1/2.
std::vector<TochField> RandomFields(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-0.05f, 0.05f);
  std::bernoulli_distribution has(0.5);
  std::vector<TochField> fields(kFrames);
  for (TochField& f : fields) {
    f.c.assign(kPoints, 0);
    f.d = Eigen::VectorXf::Zero(kPoints);
    f.y = Points3f::Zero(kPoints, 3);
    for (int i = 0; i < kPoints; ++i) {
      if (!has(rng)) continue;
      f.c[i] = 1;
      f.d(i) = u(rng);
      f.y.row(i) << u(rng), u(rng), u(rng);
    }
  }
  // Point 0 never has a correspondence.
  for (TochField& f : fields) {
    f.c[0] = 0;
    f.d(0) = 0.0f;
    f.y.row(0).setZero();
  }
  return fields;
}

/// The features of point `i` at frame `t`, with frame `k` weighed by `weight(t, k)`.
template <typename Weight>
std::array<float, kQueryTrace> Direct(const std::vector<TochField>& fields, int t, int i,
                                      Weight weight) {
  double w = 0.0, c = 0.0, d = 0.0, y[3] = {0.0, 0.0, 0.0};
  for (int k = 0; k < static_cast<int>(fields.size()); ++k) {
    const double a = weight(t, k);
    w += a;
    if (!fields[k].c[i]) continue;
    c += a;
    d += a * fields[k].d(i);
    for (int j = 0; j < 3; ++j) y[j] += a * fields[k].y(i, j);
  }
  std::array<float, kQueryTrace> out{};
  out[0] = static_cast<float>(c / w);
  if (c > 0.0) {
    for (int j = 0; j < 3; ++j) out[1 + j] = static_cast<float>(y[j] / c);
    out[4] = static_cast<float>(d / c);
  }
  return out;
}

std::vector<std::vector<int>> AllPoints() {
  std::vector<int> all(kPoints);
  for (int i = 0; i < kPoints; ++i) all[i] = i;
  return std::vector<std::vector<int>>(kFrames, all);
}

TEST(FieldTraceTest, CausalTraceIsTheDecayedMeanOfThePast) {
  const std::vector<TochField> fields = RandomFields(3);
  const auto causal = [](int t, int k) { return k <= t ? std::pow(kDecay, t - k) : 0.0; };
  FieldTrace trace(kPoints, kDecay);
  const std::vector<std::vector<float>> window = WindowTrace(fields, AllPoints(), kDecay, false);
  std::vector<float> step(kPoints * kQueryTrace);
  for (int t = 0; t < kFrames; ++t) {
    trace.Push(fields[t]);
    trace.Fill(AllPoints()[t], step.data());
    for (int i = 0; i < kPoints; ++i) {
      const auto expected = Direct(fields, t, i, causal);
      for (int a = 0; a < kQueryTrace; ++a) {
        EXPECT_NEAR(step[i * kQueryTrace + a], expected[a], kTolerance) << t << " " << i;
        EXPECT_NEAR(window[t][i * kQueryTrace + a], expected[a], kTolerance) << t << " " << i;
      }
    }
  }
  // A point that never had a correspondence has an all-zero trace.
  for (int a = 0; a < kQueryTrace; ++a) EXPECT_EQ(step[a], 0.0f);
  // After a reset the trace is the next frame alone.
  trace.Reset();
  trace.Push(fields[4]);
  trace.Fill(AllPoints()[0], step.data());
  for (int i = 0; i < kPoints; ++i) {
    EXPECT_EQ(step[i * kQueryTrace], fields[4].c[i] ? 1.0f : 0.0f);
    EXPECT_NEAR(step[i * kQueryTrace + 4], fields[4].d(i), kTolerance);
  }
}

TEST(FieldTraceTest, TwoSidedTraceWeighsBothDirections) {
  const std::vector<TochField> fields = RandomFields(5);
  const auto symmetric = [](int t, int k) { return std::pow(kDecay, std::abs(t - k)); };
  // Each frame queries a different subset of points, in its own order.
  std::vector<std::vector<int>> queries(kFrames);
  for (int t = 0; t < kFrames; ++t) {
    for (int i = kPoints - 1; i >= 0; --i) {
      if ((i + t) % 3 != 0) queries[t].push_back(i);
    }
  }
  const std::vector<std::vector<float>> window = WindowTrace(fields, queries, kDecay, true);
  for (int t = 0; t < kFrames; ++t) {
    ASSERT_EQ(window[t].size(), queries[t].size() * kQueryTrace);
    for (size_t q = 0; q < queries[t].size(); ++q) {
      const auto expected = Direct(fields, t, queries[t][q], symmetric);
      for (int a = 0; a < kQueryTrace; ++a) {
        EXPECT_NEAR(window[t][q * kQueryTrace + a], expected[a], kTolerance) << t << " " << q;
      }
    }
  }
}

}  // namespace
}  // namespace toch::filter::internal
