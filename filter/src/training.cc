#include "toch/filter/training.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "network_module.h"

namespace toch::filter {
namespace {

using internal::TochNet;

constexpr char kStepKey[] = "toch_step";
constexpr char kRngKey[] = "toch_rng";
constexpr char kModelKey[] = "model";
constexpr char kOptimizerKey[] = "optimizer";

Status PositiveFinite(const std::string& name, double value) {
  if (std::isfinite(value) && value > 0.0) return Status::Ok();
  return ViolatedConstraint(name, value, "finite and > 0");
}

/// Loads the parameters in `archive` into `net`, refusing those written with network options
/// other than `configured`.
void LoadParameters(torch::serialize::InputArchive& archive, const NetworkOptions& configured,
                    TochNet& net) {
  const NetworkOptions saved = internal::ReadOptions(archive);
  if (saved.ToJson() != configured.ToJson()) {
    throw std::runtime_error("its network options " + saved.ToJson() +
                             " differ from the configured " + configured.ToJson());
  }
  net->load(archive);
}

torch::Tensor View(const std::vector<float>& data, torch::IntArrayRef shape) {
  return torch::from_blob(const_cast<float*>(data.data()), shape, torch::kFloat32);
}

/// The batch as tensors (views of its arrays; `batch` must outlive them).
struct BatchTensors {
  torch::Tensor encoder, geometry, field, trace;
  internal::Targets targets;
};

BatchTensors ToTensors(const FieldBatch& b) {
  const int64_t B = b.batch, T = b.frames, E = b.encoder_points, Q = b.query_points;
  const size_t queries = static_cast<size_t>(B * T * Q);
  const std::pair<const char*, bool> sizes[] = {
      {"encoder_inputs",
       b.encoder_inputs.size() == static_cast<size_t>(B * T * E) * kEncoderInputs},
      {"query_geometry", b.query_geometry.size() == queries * kQueryGeometry},
      {"query_field", b.query_field.size() == queries * kQueryField},
      {"query_trace", b.query_trace.size() == queries * kQueryTrace},
      {"query_valid", b.query_valid.size() == queries},
      {"target_c", b.target_c.size() == queries},
      {"target_d", b.target_d.size() == queries},
      {"target_y", b.target_y.size() == queries * 3}};
  for (const auto& [name, ok] : sizes) {
    if (!ok)
      throw std::invalid_argument(std::string("FieldBatch::") + name + " has the wrong size");
  }
  BatchTensors t;
  t.encoder = View(b.encoder_inputs, {B, T, E, kEncoderInputs});
  t.geometry = View(b.query_geometry, {B, T, Q, kQueryGeometry});
  t.field = View(b.query_field, {B, T, Q, kQueryField});
  t.trace = View(b.query_trace, {B, T, Q, kQueryTrace});
  t.targets.valid = View(b.query_valid, {B * T, Q});
  t.targets.c = View(b.target_c, {B * T, Q});
  t.targets.d = View(b.target_d, {B * T, Q});
  t.targets.y = View(b.target_y, {B * T, Q, 3});
  return t;
}

LossTerms Accumulate(const LossTerms& a, const LossTerms& b, double scale) {
  return {a.total + scale * b.total, a.bce + scale * b.bce, a.y + scale * b.y, a.d + scale * b.d};
}

}  // namespace

Status LossOptions::Validate() const {
  for (const auto& [name, value] :
       {std::pair{"positive_weight", positive_weight}, std::pair{"y_weight", y_weight},
        std::pair{"d_weight", d_weight}, std::pair{"d_scale", d_scale}}) {
    if (Status s = PositiveFinite(std::string("LossOptions::") + name, value); !s.ok()) return s;
  }
  return Status::Ok();
}

Status TrainOptions::Validate() const {
  if (Status s = network.Validate(); !s.ok()) return s;
  if (Status s = loss.Validate(); !s.ok()) return s;
  if (batch.batch_size <= 0) {
    return ViolatedConstraint("BatchOptions::batch_size", batch.batch_size, "> 0");
  }
  if (!(batch.time_reversal_probability >= 0.0 && batch.time_reversal_probability <= 1.0)) {
    return ViolatedConstraint("BatchOptions::time_reversal_probability",
                              batch.time_reversal_probability, "in [0, 1]");
  }
  if (network.variant == NetworkVariant::kStreaming && batch.time_reversal_probability > 0.0) {
    return ViolatedConstraint("BatchOptions::time_reversal_probability",
                              batch.time_reversal_probability, "0 for a streaming (causal) model");
  }
  for (const auto& [name, value] : {std::pair{"learning_rate", learning_rate},
                                    std::pair{"restart_period", double(restart_period)},
                                    std::pair{"restart_multiplier", double(restart_multiplier)}}) {
    if (Status s = PositiveFinite(std::string("TrainOptions::") + name, value); !s.ok()) return s;
  }
  if (!(weight_decay >= 0.0) || !std::isfinite(weight_decay)) {
    return ViolatedConstraint("TrainOptions::weight_decay", weight_decay, "finite and >= 0");
  }
  if (!(min_learning_rate >= 0.0 && min_learning_rate <= learning_rate)) {
    return ViolatedConstraint("TrainOptions::min_learning_rate", min_learning_rate,
                              "in [0, learning_rate]");
  }
  if (num_threads < 0) {
    return ViolatedConstraint("TrainOptions::num_threads", num_threads, ">= 0");
  }
  return Status::Ok();
}

std::vector<float> DistanceWeights(const std::vector<float>& d, const std::vector<float>& c,
                                   double d_scale) {
  if (d.size() != c.size()) throw std::invalid_argument("DistanceWeights: d and c differ in size");
  torch::NoGradGuard guard;
  const int64_t n = static_cast<int64_t>(d.size());
  const torch::Tensor w =
      internal::DistanceWeightsTensor(View(d, {1, n}), View(c, {1, n}), d_scale).contiguous();
  return std::vector<float>(w.data_ptr<float>(), w.data_ptr<float>() + n);
}

struct Trainer::Impl {
  TrainOptions options;
  TochNet net{nullptr};
  std::unique_ptr<torch::optim::Adam> optimizer;
  int64_t step = 0;
  std::mt19937_64 rng;

  double LearningRate() const {
    int64_t t = step, period = options.restart_period;
    while (t >= period) {
      t -= period;
      period *= options.restart_multiplier;
    }
    constexpr double kPi = 3.14159265358979323846;
    return options.min_learning_rate + 0.5 * (options.learning_rate - options.min_learning_rate) *
                                           (1.0 + std::cos(kPi * double(t) / double(period)));
  }
};

Trainer::Trainer(const TrainOptions& options) : impl_(std::make_unique<Impl>()) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (options.num_threads > 0) internal::SetNumThreads(options.num_threads);
  impl_->options = options;
  torch::manual_seed(options.seed);
  impl_->rng.seed(options.seed);
  impl_->net = TochNet(options.network);
  impl_->optimizer = std::make_unique<torch::optim::Adam>(
      impl_->net->parameters(),
      torch::optim::AdamOptions(options.learning_rate).weight_decay(options.weight_decay));
}

Trainer::~Trainer() = default;
Trainer::Trainer(Trainer&&) noexcept = default;
Trainer& Trainer::operator=(Trainer&&) noexcept = default;

StepStats Trainer::Step(const FieldDataset& data) {
  const FieldBatch batch = data.DrawBatch(impl_->options.batch, impl_->options.network, impl_->rng);
  return Step(batch);
}

StepStats Trainer::Step(const FieldBatch& batch) {
  Impl& m = *impl_;
  StepStats stats;
  stats.learning_rate = m.LearningRate();
  for (auto& group : m.optimizer->param_groups()) {
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(stats.learning_rate);
  }
  m.net->train();
  const BatchTensors t = ToTensors(batch);
  m.optimizer->zero_grad();
  torch::Tensor total;
  stats.loss = internal::ComputeLoss(
      m.net->forward(t.encoder, t.geometry, t.field, t.trace, t.targets.valid), t.targets,
      m.options.loss, &total);
  total.backward();
  m.optimizer->step();
  ++m.step;
  return stats;
}

LossTerms Trainer::Loss(const FieldBatch& batch) const {
  torch::NoGradGuard guard;
  impl_->net->eval();
  const BatchTensors t = ToTensors(batch);
  return internal::ComputeLoss(
      impl_->net->forward(t.encoder, t.geometry, t.field, t.trace, t.targets.valid), t.targets,
      impl_->options.loss, nullptr);
}

LossTerms Trainer::Validate(const FieldDataset& data, int num_batches, uint64_t seed) const {
  if (data.num_windows() == 0 || num_batches <= 0) return {};
  std::mt19937_64 rng(seed);
  BatchOptions options = impl_->options.batch;
  options.random_rotation = false;
  options.time_reversal_probability = 0.0;
  LossTerms mean;
  for (int i = 0; i < num_batches; ++i) {
    const FieldBatch batch = data.DrawBatch(options, impl_->options.network, rng);
    mean = Accumulate(mean, Loss(batch), 1.0 / num_batches);
  }
  return mean;
}

int64_t Trainer::step() const { return impl_->step; }

int64_t Trainer::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : impl_->net->parameters()) n += p.numel();
  return n;
}

const TrainOptions& Trainer::options() const { return impl_->options; }

void Trainer::SaveWeights(const std::filesystem::path& path) const {
  internal::SaveNet(impl_->net, path);
}

void Trainer::SaveCheckpoint(const std::filesystem::path& path) const {
  torch::serialize::OutputArchive archive, model, optimizer;
  internal::WriteNet(impl_->net, model);
  impl_->optimizer->save(optimizer);
  archive.write(kModelKey, model);
  archive.write(kOptimizerKey, optimizer);
  archive.write(kStepKey, c10::IValue(impl_->step));
  std::ostringstream rng;
  rng << impl_->rng;
  archive.write(kRngKey, c10::IValue(rng.str()));
  try {
    archive.save_to(path.string());
  } catch (const c10::Error& e) {
    throw std::runtime_error("cannot write checkpoint '" + path.string() + "': " + e.msg());
  }
}

void Trainer::LoadWeights(const std::filesystem::path& path) {
  if (!std::filesystem::is_regular_file(path)) {
    throw std::runtime_error("weights file '" + path.string() + "' does not exist");
  }
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path.string());
    LoadParameters(archive, impl_->options.network, impl_->net);
  } catch (const c10::Error& e) {
    throw std::runtime_error("cannot read weights '" + path.string() + "': " + e.msg());
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot read weights '" + path.string() + "': " + e.what());
  }
}

void Trainer::LoadCheckpoint(const std::filesystem::path& path) {
  if (!std::filesystem::is_regular_file(path)) {
    throw std::runtime_error("checkpoint '" + path.string() + "' does not exist");
  }
  try {
    torch::serialize::InputArchive archive, model, optimizer;
    archive.load_from(path.string());
    archive.read(kModelKey, model);
    LoadParameters(model, impl_->options.network, impl_->net);
    archive.read(kOptimizerKey, optimizer);
    impl_->optimizer->load(optimizer);
    c10::IValue step, rng;
    archive.read(kStepKey, step);
    archive.read(kRngKey, rng);
    impl_->step = step.toInt();
    std::istringstream in(rng.toStringRef());
    in >> impl_->rng;
  } catch (const c10::Error& e) {
    throw std::runtime_error("cannot read checkpoint '" + path.string() + "': " + e.msg());
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot read checkpoint '" + path.string() + "': " + e.what());
  }
}

}  // namespace toch::filter
