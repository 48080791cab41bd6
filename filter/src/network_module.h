#pragma once

/// Internal: the torch modules of the denoiser (network.h) and its loss. Only the filter's torch
/// translation units include this header.

#include <torch/torch.h>

#include <filesystem>
#include <string>

#include "toch/filter/network.h"
#include "toch/filter/training.h"

namespace toch::filter::internal {

/// The network predicts `d` scaled by this, so that its last layer works in decimetres.
inline constexpr float kDistanceOutputScale = 10.0f;

/// Sets torch's intra-op threads and, when torch's BLAS is OpenBLAS, OpenBLAS's own threads, which
/// torch's setting does not reach (idle OpenBLAS threads spin and steal a busy core).
void SetNumThreads(int num_threads);

/// Max over points (dim 1) of non-negative features `h` `[M, P, C]`, padding excluded by `valid`
/// `[M, P]` (0 or 1; undefined for none). A frame with no valid point gives 0.
torch::Tensor MaskedMax(const torch::Tensor& h, const torch::Tensor& valid);

/// PointNet block: three linear layers with ReLU, a max over points, a residual layer over the
/// local and the global feature (as two halves), and LayerNorm.
class PointNetBlockImpl : public torch::nn::Module {
 public:
  PointNetBlockImpl(int in, int width);
  /// `x` `[M, P, in]` to `[M, P, width]`.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& valid);
  /// The same from the first layer's pre-activation `[M, P, width]`.
  torch::Tensor ForwardFromFirst(const torch::Tensor& first, const torch::Tensor& valid);

  torch::nn::Linear first{nullptr};

 private:
  torch::nn::Linear second_{nullptr}, third_{nullptr}, local_{nullptr}, global_{nullptr};
  torch::nn::LayerNorm norm_{nullptr};
};
TORCH_MODULE(PointNetBlock);

/// Decoder outputs at the queries.
struct DecoderOutput {
  /// `[M, Q]` logits of `c`.
  torch::Tensor logit;
  /// `[M, Q]` distances, metres.
  torch::Tensor d;
  /// `[M, Q, 3]` canonical hand points, metres.
  torch::Tensor y;
};

class TochNetImpl : public torch::nn::Module {
 public:
  explicit TochNetImpl(const NetworkOptions& options);

  /// Per-frame encoder features: `[M, E, kEncoderInputs]` to `[M, C]`.
  torch::Tensor EncodeFrames(const torch::Tensor& inputs);
  /// The GRUs over frames: `[B, T, C]` to the decoder GRU's output `[B, T, D]`. `encoder_state`
  /// and `decoder_state` are the hidden states in (undefined: zeros) and out; pass null to discard.
  torch::Tensor Temporal(const torch::Tensor& features, torch::Tensor* encoder_state,
                         torch::Tensor* decoder_state);
  /// The object-only half of the decoder's first layer: `[..., kQueryGeometry]` to `[..., W]`.
  torch::Tensor QueryFirst(const torch::Tensor& geometry);
  /// Decodes `[M, D]` temporal features at queries whose first-layer half is `query_first`
  /// `[M, Q, W]`, whose input field is `field` `[M, Q, kQueryField]` (read only with
  /// `decoder_reads_input`; may be undefined otherwise) and whose trace is `trace`
  /// `[M, Q, kQueryTrace]` (read only with `trace_decay > 0`; may be undefined otherwise);
  /// `valid` `[M, Q]` or undefined.
  DecoderOutput Decode(const torch::Tensor& temporal, const torch::Tensor& query_first,
                       const torch::Tensor& field, const torch::Tensor& trace,
                       const torch::Tensor& valid);
  /// A whole window: `encoder` `[B, T, E, kEncoderInputs]`, `geometry` `[B, T, Q, 6]`, `field`
  /// `[B, T, Q, kQueryField]`, `trace` `[B, T, Q, kQueryTrace]`, `valid` `[B, T, Q]` or
  /// `[B·T, Q]` (or undefined); outputs flattened to `[B·T, Q, ...]`.
  DecoderOutput forward(const torch::Tensor& encoder, const torch::Tensor& geometry,
                        const torch::Tensor& field, const torch::Tensor& trace,
                        const torch::Tensor& valid);

  const NetworkOptions& options() const { return options_; }

 private:
  NetworkOptions options_;
  torch::nn::ModuleList encoder_{nullptr};
  torch::nn::GRU encoder_gru_{nullptr};
  torch::nn::Linear latent_{nullptr};
  torch::nn::GRU decoder_gru_{nullptr};
  torch::nn::Linear decoder_temporal_{nullptr};
  /// The input-field half of the decoder's first layer (`decoder_reads_input` only).
  torch::nn::Linear decoder_field_{nullptr};
  /// The trace half of the decoder's first layer (`trace_decay > 0` only).
  torch::nn::Linear decoder_trace_{nullptr};
  torch::nn::ModuleList decoder_{nullptr};
  torch::nn::Linear mask_{nullptr};
  PointNetBlock head_{nullptr};
  torch::nn::Linear out_{nullptr};
};
TORCH_MODULE(TochNet);

/// Writes the options and the parameters. Throws `std::runtime_error`.
void SaveNet(TochNet& net, const std::filesystem::path& path);
/// Reads what `SaveNet` wrote. Throws `std::runtime_error` naming the file.
TochNet LoadNet(const std::filesystem::path& path);
/// Adds the options and parameters to `archive` / reads them from it.
void WriteNet(TochNet& net, torch::serialize::OutputArchive& archive);
NetworkOptions ReadOptions(torch::serialize::InputArchive& archive);

/// Eq. 4's weights `[M, Q]` from target distances `d` and the mask `m` of targets in
/// correspondence (0 or 1), per frame (row).
torch::Tensor DistanceWeightsTensor(const torch::Tensor& d, const torch::Tensor& m, double scale);

/// The targets of a batch, `[M, Q]` (`y`: `[M, Q, 3]`).
struct Targets {
  torch::Tensor c, d, y, valid;
};

/// The loss (training.h); `total` is the differentiable sum.
LossTerms ComputeLoss(const DecoderOutput& out, const Targets& targets, const LossOptions& options,
                      torch::Tensor* total);

}  // namespace toch::filter::internal
