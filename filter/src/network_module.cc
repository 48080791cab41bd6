#include "network_module.h"

#include <dlfcn.h>

#include <stdexcept>

namespace toch::filter::internal {
namespace {

namespace nn = torch::nn;

constexpr char kOptionsKey[] = "toch_network_options";

int Directions(const NetworkOptions& options) {
  return options.variant == NetworkVariant::kOffline ? 2 : 1;
}

nn::GRU MakeGru(int in, int hidden, const NetworkOptions& options) {
  return nn::GRU(nn::GRUOptions(in, hidden)
                     .batch_first(true)
                     .bidirectional(options.variant == NetworkVariant::kOffline));
}

}  // namespace

void SetNumThreads(int num_threads) {
  torch::set_num_threads(num_threads);
  using SetThreads = void (*)(int);
  if (void* symbol = dlsym(RTLD_DEFAULT, "openblas_set_num_threads")) {
    reinterpret_cast<SetThreads>(symbol)(num_threads);
  }
}

torch::Tensor MaskedMax(const torch::Tensor& h, const torch::Tensor& valid) {
  if (!valid.defined()) return std::get<0>(h.max(1));
  return std::get<0>((h * valid.unsqueeze(-1)).max(1));
}

PointNetBlockImpl::PointNetBlockImpl(int in, int width)
    : first(register_module("first", nn::Linear(in, width))),
      second_(register_module("second", nn::Linear(width, width))),
      third_(register_module("third", nn::Linear(width, width))),
      local_(register_module("residual", nn::Linear(width, width))),
      global_(register_module("pooled", nn::Linear(nn::LinearOptions(width, width).bias(false)))),
      norm_(register_module("norm", nn::LayerNorm(nn::LayerNormOptions({width})))) {}

torch::Tensor PointNetBlockImpl::forward(const torch::Tensor& x, const torch::Tensor& valid) {
  return ForwardFromFirst(first(x), valid);
}

torch::Tensor PointNetBlockImpl::ForwardFromFirst(const torch::Tensor& first_out,
                                                  const torch::Tensor& valid) {
  torch::Tensor h = torch::relu(first_out);
  h = torch::relu(second_(h));
  h = torch::relu(third_(h));
  const torch::Tensor g = MaskedMax(h, valid);
  return norm_(h + local_(h) + global_(g).unsqueeze(1));
}

TochNetImpl::TochNetImpl(const NetworkOptions& options) : options_(options) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  const int dirs = Directions(options);
  encoder_ = register_module("encoder", nn::ModuleList());
  int in = kEncoderInputs;
  for (int w : options.encoder_widths) {
    encoder_->push_back(PointNetBlock(in, w));
    in = w;
  }
  encoder_gru_ = register_module("encoder_gru", MakeGru(in, options.encoder_gru_hidden, options));
  latent_ =
      register_module("latent", nn::Linear(dirs * options.encoder_gru_hidden, options.latent_dim));
  decoder_gru_ = register_module("decoder_gru",
                                 MakeGru(options.latent_dim, options.decoder_gru_hidden, options));
  const int w0 = options.decoder_widths.front();
  decoder_temporal_ = register_module(
      "decoder_temporal",
      nn::Linear(nn::LinearOptions(dirs * options.decoder_gru_hidden, w0).bias(false)));
  if (options.decoder_reads_input) {
    decoder_field_ = register_module("decoder_field",
                                     nn::Linear(nn::LinearOptions(kQueryField, w0).bias(false)));
  }
  const bool traced = options.trace_decay > 0.0;
  if (traced) {
    decoder_trace_ = register_module("decoder_trace",
                                     nn::Linear(nn::LinearOptions(kQueryTrace, w0).bias(false)));
  }
  decoder_ = register_module("decoder", nn::ModuleList());
  in = kQueryGeometry;
  for (int w : options.decoder_widths) {
    decoder_->push_back(PointNetBlock(in, w));
    in = w;
  }
  mask_ = register_module("mask", nn::Linear(in, 1));
  head_ = register_module("head", PointNetBlock(in + 1, options.head_width));
  // y (3), 10·d, and with a trace the logit of the blend of the residual's bases.
  out_ = register_module("out", nn::Linear(options.head_width, traced ? 5 : 4));
  if (options.decoder_reads_input) {
    // The residual starts at zero: the untrained model returns its base (the input, or the even
    // blend of the input and its trace) exactly. A random start put y and d tens of centimetres
    // off, and the first steps' gradients killed every ReLU of the narrow last blocks, after
    // which the mask was a constant (measured: c_prob 0.35 at every query after 4000 steps).
    torch::NoGradGuard no_grad;
    out_->weight.zero_();
    out_->bias.zero_();
  }
}

torch::Tensor TochNetImpl::EncodeFrames(const torch::Tensor& inputs) {
  torch::Tensor h = inputs;
  for (const auto& block : *encoder_) h = block->as<PointNetBlock>()->forward(h, {});
  return std::get<0>(h.max(1));
}

torch::Tensor TochNetImpl::Temporal(const torch::Tensor& features, torch::Tensor* encoder_state,
                                    torch::Tensor* decoder_state) {
  const torch::Tensor h_enc =
      encoder_state != nullptr && encoder_state->defined() ? *encoder_state : torch::Tensor();
  auto [enc, enc_state] = encoder_gru_(features, h_enc);
  const torch::Tensor latent = latent_(enc);
  const torch::Tensor h_dec =
      decoder_state != nullptr && decoder_state->defined() ? *decoder_state : torch::Tensor();
  auto [dec, dec_state] = decoder_gru_(latent, h_dec);
  if (encoder_state != nullptr) *encoder_state = enc_state;
  if (decoder_state != nullptr) *decoder_state = dec_state;
  return dec;
}

torch::Tensor TochNetImpl::QueryFirst(const torch::Tensor& geometry) {
  return decoder_[0]->as<PointNetBlock>()->first(geometry);
}

DecoderOutput TochNetImpl::Decode(const torch::Tensor& temporal, const torch::Tensor& query_first,
                                  const torch::Tensor& field, const torch::Tensor& trace,
                                  const torch::Tensor& valid) {
  const bool traced = options_.trace_decay > 0.0;
  torch::Tensor first = query_first + decoder_temporal_(temporal).unsqueeze(1);
  if (options_.decoder_reads_input) first = first + decoder_field_(field);
  if (traced) first = first + decoder_trace_(trace);
  torch::Tensor h = decoder_[0]->as<PointNetBlock>()->ForwardFromFirst(first, valid);
  for (size_t i = 1; i < decoder_->size(); ++i)
    h = decoder_[i]->as<PointNetBlock>()->forward(h, valid);
  DecoderOutput out;
  out.logit = mask_(h).squeeze(-1);
  const torch::Tensor head =
      head_(torch::cat({h, torch::sigmoid(out.logit).unsqueeze(-1)}, -1), valid);
  const torch::Tensor yd = out_(head);
  out.y = yd.slice(-1, 0, 3);
  out.d = yd.select(-1, 3) / kDistanceOutputScale;
  if (traced) {
    // Residual on a blend of the input and its trace (network.h), where either has a
    // correspondence: field = [c, y (3), d], trace = [mean c, mean y (3), mean d].
    const torch::Tensor blend = torch::sigmoid(yd.select(-1, 4));
    const torch::Tensor w_in = field.select(-1, 0) * (1.0 - blend);
    const torch::Tensor w_trace = (trace.select(-1, 0) > 0.0).to(blend.dtype()) * blend;
    const torch::Tensor inv = 1.0 / (w_in + w_trace).clamp_min(1e-6);
    const torch::Tensor a = w_in * inv, b = w_trace * inv;
    out.y =
        out.y + field.slice(-1, 1, 4) * a.unsqueeze(-1) + trace.slice(-1, 1, 4) * b.unsqueeze(-1);
    out.d = out.d + field.select(-1, 4) * a + trace.select(-1, 4) * b;
  } else if (options_.decoder_reads_input) {
    // Residual where the input has a correspondence: field = [c, y (3), d].
    const torch::Tensor c_in = field.select(-1, 0);
    out.y = out.y + field.slice(-1, 1, 4) * c_in.unsqueeze(-1);
    out.d = out.d + field.select(-1, 4) * c_in;
  }
  return out;
}

DecoderOutput TochNetImpl::forward(const torch::Tensor& encoder, const torch::Tensor& geometry,
                                   const torch::Tensor& field, const torch::Tensor& trace,
                                   const torch::Tensor& valid) {
  const int64_t B = encoder.size(0), T = encoder.size(1);
  const torch::Tensor frames = EncodeFrames(encoder.flatten(0, 1)).view({B, T, -1});
  const torch::Tensor temporal = Temporal(frames, nullptr, nullptr).flatten(0, 1);
  return Decode(temporal, QueryFirst(geometry.flatten(0, 1)),
                field.defined() ? field.flatten(0, 1) : field,
                trace.defined() ? trace.flatten(0, 1) : trace,
                valid.defined() ? valid.reshape({B * T, -1}) : valid);
}

void WriteNet(TochNet& net, torch::serialize::OutputArchive& archive) {
  net->save(archive);
  archive.write(kOptionsKey, c10::IValue(net->options().ToJson()));
}

NetworkOptions ReadOptions(torch::serialize::InputArchive& archive) {
  c10::IValue json;
  if (!archive.try_read(kOptionsKey, json) || !json.isString()) {
    throw std::runtime_error("no network options in the archive (not a toch weights file?)");
  }
  return NetworkOptions::FromJson(json.toStringRef());
}

void SaveNet(TochNet& net, const std::filesystem::path& path) {
  torch::serialize::OutputArchive archive;
  WriteNet(net, archive);
  try {
    archive.save_to(path.string());
  } catch (const c10::Error& e) {
    throw std::runtime_error("cannot write weights '" + path.string() + "': " + e.msg());
  }
}

TochNet LoadNet(const std::filesystem::path& path) {
  if (!std::filesystem::is_regular_file(path)) {
    throw std::runtime_error("weights file '" + path.string() + "' does not exist");
  }
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path.string());
    TochNet net(ReadOptions(archive));
    net->load(archive);
    net->eval();
    return net;
  } catch (const c10::Error& e) {
    throw std::runtime_error("cannot read weights '" + path.string() + "': " + e.msg());
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot read weights '" + path.string() + "': " + e.what());
  }
}

torch::Tensor DistanceWeightsTensor(const torch::Tensor& d, const torch::Tensor& m, double scale) {
  // exp(−|s·d|) needs no max-shift: |s·d| <= s · max_distance is small.
  const torch::Tensor e = torch::exp(-(d * scale).abs()) * m;
  const torch::Tensor sum = e.sum(-1, true).clamp_min(1e-12);
  return e / sum * m.sum(-1, true);
}

LossTerms ComputeLoss(const DecoderOutput& out, const Targets& t, const LossOptions& options,
                      torch::Tensor* total) {
  const torch::Tensor valid_count = t.valid.sum().clamp_min(1.0);
  const torch::Tensor pos_weight = torch::full({1}, options.positive_weight, out.logit.options());
  const torch::Tensor bce = torch::binary_cross_entropy_with_logits(
                                out.logit, t.c, t.valid, pos_weight, at::Reduction::Sum) /
                            valid_count;
  const torch::Tensor m = t.c * t.valid;
  const torch::Tensor n = m.sum().clamp_min(1.0);
  const torch::Tensor y_term = ((out.y - t.y).square().sum(-1) * m).sum() / (3.0 * n);
  const torch::Tensor w = DistanceWeightsTensor(t.d, m, options.d_scale);
  const torch::Tensor d_term = (w * ((out.d - t.d) * options.d_scale).square() * m).sum() / n;
  const torch::Tensor sum = bce + options.y_weight * y_term + options.d_weight * d_term;
  if (total != nullptr) *total = sum;
  LossTerms terms;
  terms.total = sum.item<double>();
  terms.bce = bce.item<double>();
  terms.y = y_term.item<double>();
  terms.d = d_term.item<double>();
  return terms;
}

}  // namespace toch::filter::internal
