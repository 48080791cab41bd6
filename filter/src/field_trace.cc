#include "field_trace.h"

#include <algorithm>
#include <cassert>

namespace toch::filter::internal {
namespace {

/// Below this the sums hold no correspondence (`C` counts frames with `c = 1`, each >= a^W).
constexpr float kNoCorrespondence = 1e-6f;

}  // namespace

FieldTrace::FieldTrace(int num_points, float decay)
    : decay_(decay), c_(num_points, 0.0f), cyd_(4 * static_cast<size_t>(num_points), 0.0f) {
  assert(decay > 0.0f && decay < 1.0f);
}

void FieldTrace::Reset() {
  weight_ = 0.0f;
  std::fill(c_.begin(), c_.end(), 0.0f);
  std::fill(cyd_.begin(), cyd_.end(), 0.0f);
}

void FieldTrace::Push(const TochField& field) {
  assert(field.size() == num_points());
  weight_ = decay_ * weight_ + 1.0f;
  for (float& v : c_) v *= decay_;
  for (float& v : cyd_) v *= decay_;
  for (int i = 0; i < num_points(); ++i) {
    if (!field.c[i]) continue;
    c_[i] += 1.0f;
    float* s = cyd_.data() + 4 * static_cast<size_t>(i);
    s[0] += field.y(i, 0);
    s[1] += field.y(i, 1);
    s[2] += field.y(i, 2);
    s[3] += field.d(i);
  }
}

void FieldTrace::Sums(int i, float* out) const {
  out[0] = c_[i];
  std::copy_n(cyd_.data() + 4 * static_cast<size_t>(i), 4, out + 1);
}

void FieldTrace::Fill(const std::vector<int>& queries, float* out) const {
  float sums[5];
  for (size_t q = 0; q < queries.size(); ++q) {
    Sums(queries[q], sums);
    TraceFeatures(sums, weight_, out + q * kQueryTrace);
  }
}

void TraceFeatures(const float* sums, float weight, float* out) {
  const float c = sums[0];
  out[0] = weight > 0.0f ? c / weight : 0.0f;
  const float inv = c > kNoCorrespondence ? 1.0f / c : 0.0f;
  for (int a = 1; a < 5; ++a) out[a] = sums[a] * inv;
}

std::vector<std::vector<float>> WindowTrace(const std::vector<TochField>& fields,
                                            const std::vector<std::vector<int>>& queries,
                                            float decay, bool two_sided) {
  const size_t T = fields.size();
  assert(queries.size() == T);
  std::vector<std::vector<float>> out(T);
  if (T == 0) return out;
  const int n = fields.front().size();
  // Causal: the features as the trace goes. Two-sided: the forward sums at each frame's queries,
  // and the forward weight, for the backward pass to complete.
  std::vector<std::vector<float>> forward(T);
  std::vector<float> forward_weight(T);
  FieldTrace trace(n, decay);
  for (size_t t = 0; t < T; ++t) {
    trace.Push(fields[t]);
    if (!two_sided) {
      out[t].resize(queries[t].size() * kQueryTrace);
      trace.Fill(queries[t], out[t].data());
      continue;
    }
    forward_weight[t] = trace.weight();
    forward[t].resize(queries[t].size() * 5);
    for (size_t q = 0; q < queries[t].size(); ++q) trace.Sums(queries[t][q], &forward[t][5 * q]);
  }
  if (!two_sided) return out;
  trace.Reset();
  float sums[5];
  for (size_t k = T; k-- > 0;) {
    trace.Push(fields[k]);
    const TochField& x = fields[k];
    out[k].resize(queries[k].size() * kQueryTrace);
    for (size_t q = 0; q < queries[k].size(); ++q) {
      const int i = queries[k][q];
      trace.Sums(i, sums);
      // Frame k is in both the forward and the backward sums.
      for (int a = 0; a < 5; ++a) sums[a] += forward[k][5 * q + a];
      if (x.c[i]) {
        sums[0] -= 1.0f;
        sums[1] -= x.y(i, 0);
        sums[2] -= x.y(i, 1);
        sums[3] -= x.y(i, 2);
        sums[4] -= x.d(i);
      }
      TraceFeatures(sums, forward_weight[k] + trace.weight() - 1.0f, &out[k][q * kQueryTrace]);
    }
  }
  return out;
}

}  // namespace toch::filter::internal
