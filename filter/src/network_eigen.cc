#include "network_eigen.h"

#include <cmath>
#include <map>
#include <stdexcept>
#include <string>

namespace toch::filter::internal {
namespace {

/// LayerNorm's epsilon: LibTorch's default, which network_module.cc's blocks keep.
constexpr float kLayerNormEps = 1e-5f;

class Parameters {
 public:
  explicit Parameters(TochNet& net) {
    for (const auto& item : net->named_parameters()) tensors_.emplace(item.key(), item.value());
  }

  MatrixRM Matrix(const std::string& name) const {
    const torch::Tensor t = Get(name).to(torch::kFloat32).contiguous();
    if (t.dim() != 2) throw std::invalid_argument("parameter '" + name + "' is not a matrix");
    MatrixRM m(t.size(0), t.size(1));
    std::copy(t.data_ptr<float>(), t.data_ptr<float>() + t.numel(), m.data());
    return m;
  }

  Eigen::RowVectorXf Vector(const std::string& name) const {
    const torch::Tensor t = Get(name).to(torch::kFloat32).contiguous();
    Eigen::RowVectorXf v(t.numel());
    std::copy(t.data_ptr<float>(), t.data_ptr<float>() + t.numel(), v.data());
    return v;
  }

  bool Has(const std::string& name) const { return tensors_.count(name) > 0; }

  EigenLinear Linear(const std::string& prefix) const {
    EigenLinear l;
    l.weight = Matrix(prefix + ".weight");
    if (Has(prefix + ".bias")) l.bias = Vector(prefix + ".bias");
    return l;
  }

  EigenBlock Block(const std::string& prefix) const {
    EigenBlock b;
    b.first = Linear(prefix + ".first");
    b.second = Linear(prefix + ".second");
    b.third = Linear(prefix + ".third");
    b.local = Linear(prefix + ".residual");
    b.pooled = Linear(prefix + ".pooled");
    b.norm_weight = Vector(prefix + ".norm.weight");
    b.norm_bias = Vector(prefix + ".norm.bias");
    return b;
  }

  EigenGru Gru(const std::string& prefix) const {
    EigenGru g;
    g.weight_ih = Matrix(prefix + ".weight_ih_l0");
    g.weight_hh = Matrix(prefix + ".weight_hh_l0");
    g.bias_ih = Vector(prefix + ".bias_ih_l0");
    g.bias_hh = Vector(prefix + ".bias_hh_l0");
    return g;
  }

 private:
  const torch::Tensor& Get(const std::string& name) const {
    const auto it = tensors_.find(name);
    if (it == tensors_.end()) {
      throw std::invalid_argument("the network has no parameter '" + name + "'");
    }
    return it->second;
  }

  std::map<std::string, torch::Tensor> tensors_;
};

MatrixRM Relu(MatrixRM m) { return m.cwiseMax(0.0f); }

float Sigmoid(float x) { return 1.0f / (1.0f + std::exp(-x)); }

}  // namespace

MatrixRM EigenLinear::Apply(const MatrixRM& x) const {
  MatrixRM y = x * weight.transpose();
  if (bias.size() > 0) y.rowwise() += bias;
  return y;
}

MatrixRM EigenBlock::FromFirst(MatrixRM first_out) const {
  MatrixRM h = Relu(std::move(first_out));
  h = Relu(second.Apply(h));
  h = Relu(third.Apply(h));
  const Eigen::RowVectorXf g = h.colwise().maxCoeff();
  MatrixRM x = h + local.Apply(h);
  x.rowwise() += g * pooled.weight.transpose();
  // Layer norm over each row (biased variance, as LibTorch's).
  for (Eigen::Index r = 0; r < x.rows(); ++r) {
    auto row = x.row(r);
    const float mean = row.mean();
    const float var = (row.array() - mean).square().mean();
    row = ((row.array() - mean) / std::sqrt(var + kLayerNormEps)).matrix();
  }
  x.array().rowwise() *= norm_weight.array();
  x.rowwise() += norm_bias;
  return x;
}

Eigen::RowVectorXf EigenGru::Step(const Eigen::RowVectorXf& x, const Eigen::RowVectorXf& h) const {
  const Eigen::Index H = weight_hh.cols();
  const Eigen::RowVectorXf state = h.size() == 0 ? Eigen::RowVectorXf::Zero(H) : h;
  const Eigen::RowVectorXf gi = x * weight_ih.transpose() + bias_ih;
  const Eigen::RowVectorXf gh = state * weight_hh.transpose() + bias_hh;
  Eigen::RowVectorXf next(H);
  for (Eigen::Index k = 0; k < H; ++k) {
    const float r = Sigmoid(gi(k) + gh(k));
    const float z = Sigmoid(gi(H + k) + gh(H + k));
    const float n = std::tanh(gi(2 * H + k) + r * gh(2 * H + k));
    next(k) = (1.0f - z) * n + z * state(k);
  }
  return next;
}

EigenStreamingNet::EigenStreamingNet(TochNet& net) : options_(net->options()) {
  if (options_.variant != NetworkVariant::kStreaming) {
    throw std::invalid_argument("EigenStreamingNet: the model is not a streaming one");
  }
  torch::NoGradGuard no_grad;
  const Parameters p(net);
  for (std::size_t i = 0; i < options_.encoder_widths.size(); ++i) {
    encoder_.push_back(p.Block("encoder." + std::to_string(i)));
  }
  encoder_gru_ = p.Gru("encoder_gru");
  latent_ = p.Linear("latent");
  decoder_gru_ = p.Gru("decoder_gru");
  decoder_temporal_ = p.Linear("decoder_temporal");
  if (options_.decoder_reads_input) decoder_field_ = p.Linear("decoder_field");
  if (options_.trace_decay > 0.0) decoder_trace_ = p.Linear("decoder_trace");
  for (std::size_t i = 0; i < options_.decoder_widths.size(); ++i) {
    decoder_.push_back(p.Block("decoder." + std::to_string(i)));
  }
  mask_ = p.Linear("mask");
  head_ = p.Block("head");
  out_ = p.Linear("out");
}

Eigen::RowVectorXf EigenStreamingNet::EncodeFrame(const MatrixRM& inputs) const {
  MatrixRM h = inputs;
  for (const EigenBlock& block : encoder_) h = block.Forward(h);
  return h.colwise().maxCoeff();
}

Eigen::RowVectorXf EigenStreamingNet::Temporal(const Eigen::RowVectorXf& feature,
                                               Eigen::RowVectorXf& encoder_state,
                                               Eigen::RowVectorXf& decoder_state) const {
  encoder_state = encoder_gru_.Step(feature, encoder_state);
  Eigen::RowVectorXf latent = encoder_state * latent_.weight.transpose();
  if (latent_.bias.size() > 0) latent += latent_.bias;
  decoder_state = decoder_gru_.Step(latent, decoder_state);
  return decoder_state;
}

MatrixRM EigenStreamingNet::QueryFirst(const MatrixRM& geometry) const {
  return decoder_.front().first.Apply(geometry);
}

EigenStreamingNet::Output EigenStreamingNet::Decode(const Eigen::RowVectorXf& temporal,
                                                    const MatrixRM& query_first,
                                                    const MatrixRM& field,
                                                    const MatrixRM& trace) const {
  const bool traced = options_.trace_decay > 0.0;
  MatrixRM first = query_first;
  first.rowwise() += temporal * decoder_temporal_.weight.transpose();
  if (options_.decoder_reads_input) first += decoder_field_.Apply(field);
  if (traced) first += decoder_trace_.Apply(trace);
  MatrixRM h = decoder_.front().FromFirst(std::move(first));
  for (std::size_t i = 1; i < decoder_.size(); ++i) h = decoder_[i].Forward(h);
  Output out;
  out.logit = mask_.Apply(h).col(0);
  MatrixRM with_mask(h.rows(), h.cols() + 1);
  with_mask.leftCols(h.cols()) = h;
  for (Eigen::Index q = 0; q < h.rows(); ++q) with_mask(q, h.cols()) = Sigmoid(out.logit(q));
  const MatrixRM yd = out_.Apply(head_.Forward(with_mask));
  out.y = yd.leftCols(3);
  out.d = yd.col(3) / kDistanceOutputScale;
  const Eigen::Index Q = h.rows();
  if (traced) {
    // As TochNetImpl::Decode: the residual on a blend of the input and its trace.
    for (Eigen::Index q = 0; q < Q; ++q) {
      const float blend = Sigmoid(yd(q, 4));
      const float w_in = field(q, 0) * (1.0f - blend);
      const float w_trace = (trace(q, 0) > 0.0f ? 1.0f : 0.0f) * blend;
      const float inv = 1.0f / std::max(w_in + w_trace, 1e-6f);
      const float a = w_in * inv, b = w_trace * inv;
      for (int k = 0; k < 3; ++k) out.y(q, k) += field(q, 1 + k) * a + trace(q, 1 + k) * b;
      out.d(q) += field(q, 4) * a + trace(q, 4) * b;
    }
  } else if (options_.decoder_reads_input) {
    for (Eigen::Index q = 0; q < Q; ++q) {
      const float c_in = field(q, 0);
      for (int k = 0; k < 3; ++k) out.y(q, k) += field(q, 1 + k) * c_in;
      out.d(q) += field(q, 4) * c_in;
    }
  }
  return out;
}

}  // namespace toch::filter::internal
