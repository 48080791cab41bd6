#include "toch/filter/denoiser.h"

#include <algorithm>
#include <stdexcept>

#include "field_trace.h"
#include "network_eigen.h"
#include "network_module.h"
#include "network_query.h"

namespace toch::filter {
namespace {

using internal::TochNet;

void ApplyThreads(const DenoiserOptions& options) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (options.num_threads > 0) internal::SetNumThreads(options.num_threads);
}

/// What a denoiser keeps per object.
struct ObjectState {
  int num_points = 0;
  /// `[N, 6]` normalised xyz and normals.
  torch::Tensor geometry;
  /// `[N, W]`: the object-only half of the decoder's first layer at every point; undefined where
  /// the step runs in Eigen, which keeps its own.
  torch::Tensor query_first;
  std::vector<int> encoder_points;
  std::unique_ptr<internal::QueryRegion> region;
};

ObjectState PrepareObject(TochNet& net, const ObjectGeometry& object, uint64_t seed,
                          bool torch_query_first = true) {
  ObjectState state;
  state.num_points = object.size();
  const int n = state.num_points;
  torch::Tensor geometry = torch::empty({n, kQueryGeometry});
  float* g = geometry.data_ptr<float>();
  for (int i = 0; i < n; ++i) {
    const Eigen::RowVector3f p = (object.points.row(i) - object.centre.transpose()) / object.radius;
    for (int a = 0; a < 3; ++a) {
      g[i * kQueryGeometry + a] = p(a);
      g[i * kQueryGeometry + 3 + a] = object.normals(i, a);
    }
  }
  state.geometry = geometry;
  if (torch_query_first) state.query_first = net->QueryFirst(geometry);
  state.encoder_points = internal::ChooseEncoderPoints(n, net->options().encoder_points, seed);
  state.region =
      std::make_unique<internal::QueryRegion>(object.points, net->options().query_radius);
  return state;
}

/// Writes frame `field`'s encoder inputs at the encoder's points into `out`
/// (`E x kEncoderInputs`).
void FillEncoderInputs(const ObjectState& object, const FieldFrame& field, float* out) {
  const float* g = object.geometry.data_ptr<float>();
  for (size_t e = 0; e < object.encoder_points.size(); ++e) {
    const int i = object.encoder_points[e];
    float* x = out + e * kEncoderInputs;
    const float* gi = g + static_cast<size_t>(i) * kQueryGeometry;
    x[0] = gi[0];
    x[1] = gi[1];
    x[2] = gi[2];
    x[3] = field.c[i] ? 1.0f : 0.0f;
    x[4] = field.y(i, 0);
    x[5] = field.y(i, 1);
    x[6] = field.y(i, 2);
    x[7] = field.d(i);
    x[8] = gi[3];
    x[9] = gi[4];
    x[10] = gi[5];
  }
}

/// Writes `field`'s query inputs (`kQueryField` per query: c, y, d) at `queries` into `out`.
void FillQueryField(const FieldFrame& field, const std::vector<int>& queries, float* out) {
  for (size_t q = 0; q < queries.size(); ++q) {
    const int i = queries[q];
    float* x = out + q * kQueryField;
    x[0] = field.c[i] ? 1.0f : 0.0f;
    x[1] = field.y(i, 0);
    x[2] = field.y(i, 1);
    x[3] = field.y(i, 2);
    x[4] = field.d(i);
  }
}

DenoisedField EmptyField(int n) {
  DenoisedField out;
  out.c_prob = Eigen::VectorXf::Zero(n);
  out.d = Eigen::VectorXf::Zero(n);
  out.y = Points3f::Zero(n, 3);
  return out;
}

/// Scatters the first `queries.size()` outputs of row `row` of `out` into `field`.
void Scatter(const internal::DecoderOutput& out, int64_t row, const std::vector<int>& queries,
             DenoisedField& field) {
  const torch::Tensor prob = torch::sigmoid(out.logit[row]).contiguous();
  const torch::Tensor d = out.d[row].contiguous();
  const torch::Tensor y = out.y[row].contiguous();
  const float* p = prob.data_ptr<float>();
  const float* dp = d.data_ptr<float>();
  const float* yp = y.data_ptr<float>();
  for (size_t q = 0; q < queries.size(); ++q) {
    const int i = queries[q];
    field.c_prob(i) = p[q];
    field.d(i) = dp[q];
    field.y.row(i) << yp[3 * q], yp[3 * q + 1], yp[3 * q + 2];
  }
  field.queried = queries;
}

void CheckSize(const ObjectState& object, const FieldFrame& field) {
  if (object.num_points == 0) throw std::logic_error("denoiser: SetObject was not called");
  if (field.size() != object.num_points || field.d.size() != object.num_points ||
      field.y.rows() != object.num_points) {
    throw std::invalid_argument("denoiser: a field of " + std::to_string(field.size()) +
                                " points for an object of " + std::to_string(object.num_points));
  }
}

}  // namespace

TochField DenoisedField::ToField(float threshold) const {
  TochField field;
  const int n = size();
  field.c.assign(n, 0);
  field.d = Eigen::VectorXf::Zero(n);
  field.y = Points3f::Zero(n, 3);
  for (int i = 0; i < n; ++i) {
    if (c_prob(i) <= threshold) continue;
    field.c[i] = 1;
    field.d(i) = d(i);
    field.y.row(i) = y.row(i);
  }
  return field;
}

DenoisedField DenoisedField::FromField(const TochField& field) {
  DenoisedField out;
  const int n = field.size();
  out.c_prob.resize(n);
  for (int i = 0; i < n; ++i) out.c_prob(i) = field.c[i] != 0 ? 1.0f : 0.0f;
  out.d = field.d;
  out.y = field.y;
  out.queried.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) out.queried[static_cast<std::size_t>(i)] = i;
  return out;
}

Status DenoiserOptions::Validate() const {
  if (num_threads < 0) {
    return ViolatedConstraint("DenoiserOptions::num_threads", num_threads, ">= 0");
  }
  if (max_queries < 0) {
    return ViolatedConstraint("DenoiserOptions::max_queries", max_queries, ">= 0");
  }
  return Status::Ok();
}

NetworkOptions ReadNetworkOptions(const std::filesystem::path& weights) {
  if (!std::filesystem::is_regular_file(weights)) {
    throw std::runtime_error("weights file '" + weights.string() + "' does not exist");
  }
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(weights.string());
    return internal::ReadOptions(archive);
  } catch (const c10::Error& e) {
    throw std::runtime_error("cannot read weights '" + weights.string() + "': " + e.msg());
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot read weights '" + weights.string() + "': " + e.what());
  }
}

struct DenoiserWeights::Impl {
  std::filesystem::path path;
  TochNet net{nullptr};
  /// The streaming step in Eigen, for a streaming model.
  std::shared_ptr<const internal::EigenStreamingNet> eigen;
};

DenoiserWeights::DenoiserWeights() : impl_(std::make_unique<Impl>()) {}
DenoiserWeights::~DenoiserWeights() = default;

std::shared_ptr<const DenoiserWeights> DenoiserWeights::Load(const std::filesystem::path& weights,
                                                             const DenoiserOptions& options) {
  ApplyThreads(options);
  std::shared_ptr<DenoiserWeights> loaded(new DenoiserWeights());
  loaded->impl_->path = weights;
  loaded->impl_->net = internal::LoadNet(weights);
  if (loaded->impl_->net->options().variant == NetworkVariant::kStreaming) {
    loaded->impl_->eigen = std::make_shared<internal::EigenStreamingNet>(loaded->impl_->net);
  }
  return loaded;
}

const NetworkOptions& DenoiserWeights::network() const { return impl_->net->options(); }
const std::filesystem::path& DenoiserWeights::path() const { return impl_->path; }

struct StreamingDenoiser::Impl {
  DenoiserOptions options;
  /// Keeps the shared module alive (null when the denoiser loaded its own).
  std::shared_ptr<const DenoiserWeights> weights;
  TochNet net{nullptr};
  /// The Eigen step (`DenoiserBackend::kEigen`), or null.
  std::shared_ptr<const internal::EigenStreamingNet> eigen;
  ObjectState object;
  torch::Tensor encoder_state, decoder_state;
  /// The Eigen step's state: the object half of the decoder's first layer, the GRUs' states.
  internal::MatrixRM eigen_query_first;
  Eigen::RowVectorXf eigen_encoder_state, eigen_decoder_state;
  /// The input field's trace at every point (`trace_decay > 0` only).
  std::unique_ptr<internal::FieldTrace> trace;
  std::vector<float> encoder_inputs;
};

StreamingDenoiser::StreamingDenoiser(const std::filesystem::path& weights,
                                     const DenoiserOptions& options)
    : impl_(std::make_unique<Impl>()) {
  ApplyThreads(options);
  impl_->options = options;
  impl_->net = internal::LoadNet(weights);
  if (impl_->net->options().variant != NetworkVariant::kStreaming) {
    throw std::runtime_error("weights '" + weights.string() +
                             "' hold an offline model; StreamingDenoiser needs a streaming one");
  }
  if (options.backend == DenoiserBackend::kEigen) {
    impl_->eigen = std::make_shared<internal::EigenStreamingNet>(impl_->net);
  }
}

StreamingDenoiser::StreamingDenoiser(std::shared_ptr<const DenoiserWeights> weights,
                                     const DenoiserOptions& options)
    : impl_(std::make_unique<Impl>()) {
  if (!weights) throw std::invalid_argument("StreamingDenoiser: the weights are null");
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (weights->network().variant != NetworkVariant::kStreaming) {
    throw std::runtime_error("weights '" + weights->path().string() +
                             "' hold an offline model; StreamingDenoiser needs a streaming one");
  }
  impl_->options = options;
  impl_->net = weights->impl_->net;
  if (options.backend == DenoiserBackend::kEigen) impl_->eigen = weights->impl_->eigen;
  impl_->weights = std::move(weights);
}

StreamingDenoiser::~StreamingDenoiser() = default;
StreamingDenoiser::StreamingDenoiser(StreamingDenoiser&&) noexcept = default;
StreamingDenoiser& StreamingDenoiser::operator=(StreamingDenoiser&&) noexcept = default;

void StreamingDenoiser::SetObject(const ObjectGeometry& object) {
  torch::InferenceMode guard;
  impl_->object = PrepareObject(impl_->net, object, impl_->options.seed, !impl_->eigen);
  if (impl_->eigen) {
    const torch::Tensor& g = impl_->object.geometry;
    impl_->eigen_query_first = impl_->eigen->QueryFirst(
        Eigen::Map<const internal::MatrixRM>(g.data_ptr<float>(), g.size(0), g.size(1)));
  }
  impl_->encoder_inputs.assign(impl_->object.encoder_points.size() * kEncoderInputs, 0.0f);
  const double decay = impl_->net->options().trace_decay;
  impl_->trace = decay > 0.0 ? std::make_unique<internal::FieldTrace>(impl_->object.num_points,
                                                                      static_cast<float>(decay))
                             : nullptr;
  Reset();
}

void StreamingDenoiser::Reset() {
  impl_->encoder_state = torch::Tensor();
  impl_->decoder_state = torch::Tensor();
  impl_->eigen_encoder_state.resize(0);
  impl_->eigen_decoder_state.resize(0);
  if (impl_->trace) impl_->trace->Reset();
}

DenoisedField StreamingDenoiser::Step(const FieldFrame& noisy) {
  Impl& m = *impl_;
  CheckSize(m.object, noisy);
  if (m.eigen) return StepEigen(noisy);
  torch::InferenceMode guard;
  FillEncoderInputs(m.object, noisy, m.encoder_inputs.data());
  const int64_t e = static_cast<int64_t>(m.object.encoder_points.size());
  const torch::Tensor inputs =
      torch::from_blob(m.encoder_inputs.data(), {1, e, kEncoderInputs}, torch::kFloat32);
  const torch::Tensor frame = m.net->EncodeFrames(inputs);
  const torch::Tensor temporal =
      m.net->Temporal(frame.unsqueeze(1), &m.encoder_state, &m.decoder_state).squeeze(1);
  if (m.trace) m.trace->Push(noisy);
  DenoisedField out = EmptyField(m.object.num_points);
  const std::vector<int> queries =
      internal::CapQueries(m.object.region->Select(noisy.c), m.options.max_queries);
  if (queries.empty()) return out;
  const torch::Tensor index =
      torch::from_blob(const_cast<int*>(queries.data()), {static_cast<int64_t>(queries.size())},
                       torch::kInt32)
          .to(torch::kInt64);
  const torch::Tensor first = m.object.query_first.index_select(0, index).unsqueeze(0);
  torch::Tensor field = torch::empty({1, static_cast<int64_t>(queries.size()), kQueryField});
  FillQueryField(noisy, queries, field.data_ptr<float>());
  torch::Tensor trace;
  if (m.trace) {
    trace = torch::empty({1, static_cast<int64_t>(queries.size()), kQueryTrace});
    m.trace->Fill(queries, trace.data_ptr<float>());
  }
  Scatter(m.net->Decode(temporal, first, field, trace, {}), 0, queries, out);
  return out;
}

DenoisedField StreamingDenoiser::StepEigen(const FieldFrame& noisy) {
  using internal::MatrixRM;
  Impl& m = *impl_;
  FillEncoderInputs(m.object, noisy, m.encoder_inputs.data());
  const auto e = static_cast<Eigen::Index>(m.object.encoder_points.size());
  const Eigen::RowVectorXf frame =
      m.eigen->EncodeFrame(Eigen::Map<const MatrixRM>(m.encoder_inputs.data(), e, kEncoderInputs));
  const Eigen::RowVectorXf temporal =
      m.eigen->Temporal(frame, m.eigen_encoder_state, m.eigen_decoder_state);
  if (m.trace) m.trace->Push(noisy);
  DenoisedField out = EmptyField(m.object.num_points);
  const std::vector<int> queries =
      internal::CapQueries(m.object.region->Select(noisy.c), m.options.max_queries);
  if (queries.empty()) return out;
  const auto q = static_cast<Eigen::Index>(queries.size());
  MatrixRM first(q, m.eigen_query_first.cols());
  for (Eigen::Index i = 0; i < q; ++i) first.row(i) = m.eigen_query_first.row(queries[i]);
  MatrixRM field(q, kQueryField);
  FillQueryField(noisy, queries, field.data());
  MatrixRM trace;
  if (m.trace) {
    trace.resize(q, kQueryTrace);
    m.trace->Fill(queries, trace.data());
  }
  const internal::EigenStreamingNet::Output decoded =
      m.eigen->Decode(temporal, first, field, trace);
  for (Eigen::Index i = 0; i < q; ++i) {
    const int point = queries[static_cast<std::size_t>(i)];
    out.c_prob(point) = 1.0f / (1.0f + std::exp(-decoded.logit(i)));
    out.d(point) = decoded.d(i);
    out.y.row(point) = decoded.y.row(i);
  }
  out.queried = queries;
  return out;
}

const NetworkOptions& StreamingDenoiser::network() const { return impl_->net->options(); }

struct OfflineDenoiser::Impl {
  DenoiserOptions options;
  /// Keeps the shared module alive (null when the denoiser loaded its own).
  std::shared_ptr<const DenoiserWeights> weights;
  TochNet net{nullptr};
};

OfflineDenoiser::OfflineDenoiser(const std::filesystem::path& weights,
                                 const DenoiserOptions& options)
    : impl_(std::make_unique<Impl>()) {
  ApplyThreads(options);
  impl_->options = options;
  impl_->net = internal::LoadNet(weights);
}

OfflineDenoiser::OfflineDenoiser(std::shared_ptr<const DenoiserWeights> weights,
                                 const DenoiserOptions& options)
    : impl_(std::make_unique<Impl>()) {
  if (!weights) throw std::invalid_argument("OfflineDenoiser: the weights are null");
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  impl_->options = options;
  impl_->net = weights->impl_->net;
  impl_->weights = std::move(weights);
}

OfflineDenoiser::~OfflineDenoiser() = default;
OfflineDenoiser::OfflineDenoiser(OfflineDenoiser&&) noexcept = default;
OfflineDenoiser& OfflineDenoiser::operator=(OfflineDenoiser&&) noexcept = default;

namespace {

/// Runs the whole window: encodes each frame at `encoder`'s points and decodes frame `t` at
/// `queries[t]`, points of `decoder`, whose input fields are `query_window`.
std::vector<DenoisedField> RunWindow(TochNet& net, const ObjectState& encoder,
                                     const ObjectState& decoder,
                                     const std::vector<FieldFrame>& window,
                                     const std::vector<FieldFrame>& query_window,
                                     const std::vector<std::vector<int>>& queries) {
  const int64_t T = static_cast<int64_t>(window.size());
  std::vector<DenoisedField> out(window.size(), EmptyField(decoder.num_points));
  if (T == 0) return out;
  const int64_t E = static_cast<int64_t>(encoder.encoder_points.size());
  int64_t Q = 1;
  for (const std::vector<int>& q : queries)
    Q = std::max<int64_t>(Q, static_cast<int64_t>(q.size()));
  torch::Tensor inputs = torch::empty({1, T, E, kEncoderInputs});
  torch::Tensor first = torch::zeros({T, Q, decoder.query_first.size(1)});
  torch::Tensor field = torch::zeros({T, Q, kQueryField});
  torch::Tensor valid = torch::zeros({T, Q});
  const NetworkOptions& options = net->options();
  torch::Tensor trace;
  std::vector<std::vector<float>> traces;
  if (options.trace_decay > 0.0) {
    trace = torch::zeros({T, Q, kQueryTrace});
    traces = internal::WindowTrace(query_window, queries, static_cast<float>(options.trace_decay),
                                   options.variant == NetworkVariant::kOffline);
  }
  for (int64_t t = 0; t < T; ++t) {
    FillEncoderInputs(encoder, window[t], inputs.data_ptr<float>() + t * E * kEncoderInputs);
    const auto& q = queries[t];
    if (q.empty()) continue;
    const int64_t n = static_cast<int64_t>(q.size());
    const torch::Tensor index =
        torch::from_blob(const_cast<int*>(q.data()), {n}, torch::kInt32).to(torch::kInt64);
    first[t].slice(0, 0, n).copy_(decoder.query_first.index_select(0, index));
    FillQueryField(query_window[t], q, field.data_ptr<float>() + t * Q * kQueryField);
    if (trace.defined()) {
      std::copy(traces[t].begin(), traces[t].end(), trace.data_ptr<float>() + t * Q * kQueryTrace);
    }
    valid[t].slice(0, 0, n).fill_(1.0f);
  }
  const torch::Tensor frames = net->EncodeFrames(inputs.flatten(0, 1)).unsqueeze(0);
  const torch::Tensor temporal = net->Temporal(frames, nullptr, nullptr).squeeze(0);
  const internal::DecoderOutput decoded = net->Decode(temporal, first, field, trace, valid);
  for (int64_t t = 0; t < T; ++t) {
    if (!queries[t].empty()) Scatter(decoded, t, queries[t], out[t]);
  }
  return out;
}

}  // namespace

std::vector<DenoisedField> OfflineDenoiser::Run(const ObjectGeometry& geometry,
                                                const std::vector<FieldFrame>& window) {
  Impl& m = *impl_;
  torch::InferenceMode guard;
  const ObjectState object = PrepareObject(m.net, geometry, m.options.seed);
  std::vector<std::vector<int>> queries(window.size());
  for (size_t t = 0; t < window.size(); ++t) {
    CheckSize(object, window[t]);
    queries[t] = internal::CapQueries(object.region->Select(window[t].c), m.options.max_queries);
  }
  return RunWindow(m.net, object, object, window, window, queries);
}

std::vector<DenoisedField> OfflineDenoiser::Run(const ObjectGeometry& encoder_object,
                                                const std::vector<FieldFrame>& window,
                                                const ObjectGeometry& query_object,
                                                const std::vector<FieldFrame>& query_window) {
  Impl& m = *impl_;
  torch::InferenceMode guard;
  const ObjectState encoder = PrepareObject(m.net, encoder_object, m.options.seed);
  const ObjectState decoder = PrepareObject(m.net, query_object, m.options.seed);
  // The query region over both point sets at once: the query object's points (after the
  // encoder's) within the radius of an encoder point with `c = 1`.
  const int n = encoder.num_points;
  Points3f both(n + query_object.size(), 3);
  both.topRows(n) = encoder_object.points;
  both.bottomRows(query_object.size()) = query_object.points;
  const internal::QueryRegion region(both, m.net->options().query_radius);
  std::vector<std::vector<int>> queries(window.size());
  std::vector<uint8_t> c(static_cast<size_t>(both.rows()), 0);
  if (query_window.size() != window.size()) {
    throw std::invalid_argument("denoiser: " + std::to_string(query_window.size()) +
                                " query fields for a window of " + std::to_string(window.size()));
  }
  for (size_t t = 0; t < window.size(); ++t) {
    CheckSize(encoder, window[t]);
    CheckSize(decoder, query_window[t]);
    std::copy(window[t].c.begin(), window[t].c.end(), c.begin());
    std::vector<int> selected;
    for (int i : region.Select(c)) {
      if (i >= n) selected.push_back(i - n);
    }
    queries[t] = internal::CapQueries(selected, m.options.max_queries);
  }
  return RunWindow(m.net, encoder, decoder, window, query_window, queries);
}

const NetworkOptions& OfflineDenoiser::network() const { return impl_->net->options(); }

}  // namespace toch::filter
