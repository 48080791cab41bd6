#pragma once

/// Internal: the per-point trace of the input field over frames, which a decoder with a positive
/// `NetworkOptions::trace_decay` reads at its queries. Shared by the dataset (training) and the
/// denoisers (inference), so that both compute it the same way.
///
/// For a decay `a`, the causal sums at frame `t` over the frames `k <= t` since the last reset are
///
///   W = sum a^(t-k),   C_i = sum a^(t-k) c_ik,   Y_i = sum a^(t-k) c_ik y_ik,
///   D_i = sum a^(t-k) c_ik d_ik,
///
/// and the features of point `i` are `[C_i / W, Y_i / C_i, D_i / C_i]` (5): how often the point
/// had a correspondence lately, and its mean `y` and `d` when it had one (zero when it never had).
/// The two-sided trace (the offline model's) weighs frame `k` by `a^|t-k|` over a window: the
/// forward and the backward sums, less frame `t` counted twice.

#include <vector>

#include "toch/core/field.h"
#include "toch/filter/network.h"

namespace toch::filter::internal {

/// The causal sums over all of an object's points.
class FieldTrace {
 public:
  /// Precondition: `0 < decay < 1`.
  FieldTrace(int num_points, float decay);

  /// Forgets every frame.
  void Reset();
  /// Ages the sums by one frame and adds `field`. Precondition: `field` has `num_points` points.
  void Push(const TochField& field);
  /// Writes the features at `queries` (`kQueryTrace` each) into `out`.
  void Fill(const std::vector<int>& queries, float* out) const;

  int num_points() const { return static_cast<int>(c_.size()); }
  /// `W` above.
  float weight() const { return weight_; }
  /// Writes point `i`'s sums `[C, Y (3), D]` into `out` (5).
  void Sums(int i, float* out) const;

 private:
  float decay_;
  float weight_ = 0.0f;
  std::vector<float> c_;
  /// `c·y` (3 per point) then `c·d` (1 per point), as `[y0 y1 y2 d]`.
  std::vector<float> cyd_;
};

/// The features `out` (`kQueryTrace`) of sums `[C, Y (3), D]` over a total weight `weight`.
void TraceFeatures(const float* sums, float weight, float* out);

/// The features of a whole window at each frame's queries: `out[t]` holds
/// `queries[t].size() x kQueryTrace`. Causal (what `FieldTrace` gives frame by frame from a
/// reset) or two-sided. Preconditions: `queries.size() == fields.size()`, every field has the same
/// point count, `0 < decay < 1`.
std::vector<std::vector<float>> WindowTrace(const std::vector<TochField>& fields,
                                            const std::vector<std::vector<int>>& queries,
                                            float decay, bool two_sided);

}  // namespace toch::filter::internal
