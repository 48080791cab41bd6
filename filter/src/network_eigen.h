#pragma once

/// The streaming network's one-frame step in Eigen, for inference (filter/ only).
///
/// The same computation as `TochNetImpl`'s `EncodeFrames`, `Temporal` (one step) and `Decode`
/// (network_module.cc), on the same parameters, copied once from a loaded `TochNet`. A step of the
/// shipped model is a few thousand small matrix products; LibTorch spends most of its time per
/// operator rather than in arithmetic there, which Eigen does not. The results agree with
/// LibTorch's to float rounding (tested in filter_network_test.cc).
///
/// Layouts: row-major, one row per point or query. Matrices are `[rows, features]`.

#include <Eigen/Core>
#include <vector>

#include "network_module.h"

namespace toch::filter::internal {

using MatrixRM = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// `y = x Wᵀ + b` on every row.
struct EigenLinear {
  MatrixRM weight;          // [out, in]
  Eigen::RowVectorXf bias;  // [out], empty without a bias
  MatrixRM Apply(const MatrixRM& x) const;
};

/// PointNet block (network_module.h): three linear + ReLU, a residual and a pooled term, and a
/// layer norm.
struct EigenBlock {
  EigenLinear first, second, third, local, pooled;
  Eigen::RowVectorXf norm_weight, norm_bias;
  MatrixRM Forward(const MatrixRM& x) const { return FromFirst(first.Apply(x)); }
  MatrixRM FromFirst(MatrixRM first_out) const;
};

/// One step of a unidirectional GRU layer, PyTorch's gate order (r, z, n).
struct EigenGru {
  MatrixRM weight_ih, weight_hh;  // [3H, in], [3H, H]
  Eigen::RowVectorXf bias_ih, bias_hh;
  /// The next hidden state; an empty `h` is the zero state.
  Eigen::RowVectorXf Step(const Eigen::RowVectorXf& x, const Eigen::RowVectorXf& h) const;
};

class EigenStreamingNet {
 public:
  /// Copies the parameters of a streaming `net`. Throws `std::invalid_argument` for an offline
  /// model.
  explicit EigenStreamingNet(TochNet& net);

  /// One frame's encoder feature from its inputs `[E, kEncoderInputs]`.
  Eigen::RowVectorXf EncodeFrame(const MatrixRM& inputs) const;
  /// One step of both GRUs from their states (empty: zero) and the latent between them; returns
  /// the decoder GRU's output, and updates the states.
  Eigen::RowVectorXf Temporal(const Eigen::RowVectorXf& feature, Eigen::RowVectorXf& encoder_state,
                              Eigen::RowVectorXf& decoder_state) const;
  /// The object-only half of the decoder's first layer at every point, `[N, W]`.
  MatrixRM QueryFirst(const MatrixRM& geometry) const;

  struct Output {
    Eigen::VectorXf logit;
    Eigen::VectorXf d;
    MatrixRM y;  // [Q, 3]
  };
  /// The decoder at `Q` queries: their rows of `QueryFirst`, their input field `[Q,
  /// kQueryField]` and trace `[Q, kQueryTrace]` (unused by a model without them).
  Output Decode(const Eigen::RowVectorXf& temporal, const MatrixRM& query_first,
                const MatrixRM& field, const MatrixRM& trace) const;

 private:
  NetworkOptions options_;
  std::vector<EigenBlock> encoder_;
  EigenGru encoder_gru_, decoder_gru_;
  EigenLinear latent_, decoder_temporal_, decoder_field_, decoder_trace_;
  std::vector<EigenBlock> decoder_;
  EigenLinear mask_;
  EigenBlock head_;
  EigenLinear out_;
};

}  // namespace toch::filter::internal
