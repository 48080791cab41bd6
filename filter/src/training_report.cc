#include <chrono>
#include <cmath>
#include <iomanip>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "toch/core/metrics.h"
#include "toch/filter/denoiser.h"
#include "toch/filter/network_hand.h"
#include "toch/filter/training.h"

namespace toch::filter {
namespace {

/// Running sums behind `FieldErrors`.
struct ErrorSums {
  int64_t true_positive = 0, false_positive = 0, false_negative = 0;
  double d_sum = 0.0, y_sum = 0.0, contact_d_sum = 0.0;
  int64_t contact = 0;
  double contact_iou_pct_sum = 0.0;
  int64_t contact_frames = 0;

  void Add(const TochField& field, const TochField& clean, double contact_distance) {
    for (int i = 0; i < clean.size(); ++i) {
      const bool f = field.c[i] != 0, c = clean.c[i] != 0;
      if (f && !c) ++false_positive;
      if (!f && c) ++false_negative;
      if (!(f && c)) continue;
      ++true_positive;
      const double d_error = std::abs(double(field.d(i)) - double(clean.d(i)));
      d_sum += d_error;
      y_sum += (field.y.row(i) - clean.y.row(i)).norm();
      if (std::abs(clean.d(i)) <= contact_distance) {
        contact_d_sum += d_error;
        ++contact;
      }
    }
    const ContactOptions contact_options{contact_distance};
    if (const std::optional<double> iou = ContactIouPercent(ContactMap(field, contact_options),
                                                            ContactMap(clean, contact_options))) {
      contact_iou_pct_sum += *iou;
      ++contact_frames;
    }
  }

  FieldErrors Errors() const {
    FieldErrors e;
    const auto ratio = [](double a, double b) { return b > 0.0 ? a / b : 0.0; };
    e.precision = ratio(true_positive, true_positive + false_positive);
    e.recall = ratio(true_positive, true_positive + false_negative);
    e.f1 = ratio(2.0 * e.precision * e.recall, e.precision + e.recall);
    e.d_error_mm = 1e3 * ratio(d_sum, true_positive);
    e.y_error_mm = 1e3 * ratio(y_sum, true_positive);
    e.d_contact_error_mm = 1e3 * ratio(contact_d_sum, contact);
    e.contact_iou_pct = ratio(contact_iou_pct_sum, contact_frames);
    return e;
  }
};

std::string Row(const std::string& name, const FieldErrors& e) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(3) << "| " << name << " | " << e.precision << " | "
      << e.recall << " | " << e.f1 << " | " << std::setprecision(2) << e.d_error_mm << " | "
      << e.d_contact_error_mm << " | " << e.y_error_mm << " | " << std::setprecision(1)
      << e.contact_iou_pct << " |\n";
  return out.str();
}

}  // namespace

Status EvaluationOptions::Validate() const {
  if (num_points <= 0) {
    return ViolatedConstraint("EvaluationOptions::num_points", num_points, "> 0");
  }
  if (!(contact_distance > 0.0) || !std::isfinite(contact_distance)) {
    return ViolatedConstraint("EvaluationOptions::contact_distance", contact_distance,
                              "finite and > 0");
  }
  if (!(threshold > 0.0f && threshold < 1.0f)) {
    return ViolatedConstraint("EvaluationOptions::threshold", threshold, "in (0, 1)");
  }
  return Status::Ok();
}

std::string EvaluationReport::ToMarkdown() const {
  std::ostringstream out;
  out << "Split `" << split << "`: " << num_runs << " runs, " << num_frames << " frames; network "
      << std::fixed << std::setprecision(2) << network_ms_per_frame << " ms per frame.\n\n"
      << "| field | mask precision | mask recall | mask F1 | d error (mm) | d error in contact "
         "(mm) | y error (mm) | contact IoU (%) |\n"
      << "|---|---|---|---|---|---|---|---|\n"
      << Row("noisy input", noisy) << Row("denoised", denoised);
  return out.str();
}

EvaluationReport Evaluate(const std::filesystem::path& weights, const FieldDataset& data,
                          const std::string& split, const EvaluationOptions& options) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  const NetworkOptions network = ReadNetworkOptions(weights);
  if (network.hand_fingerprint != StoredHandFingerprint(data.hand())) {
    throw std::invalid_argument(
        weights.string() + " was trained on the hand model '" + network.hand_fingerprint +
        "' (empty: the embedded hand), but the fields are computed on '" +
        StoredHandFingerprint(data.hand()) + "': evaluate with the --hand it was trained on");
  }
  const bool streaming = network.variant == NetworkVariant::kStreaming;
  DenoiserOptions denoiser_options;
  denoiser_options.num_threads = 0;
  std::unique_ptr<StreamingDenoiser> stream;
  std::unique_ptr<OfflineDenoiser> offline;
  if (streaming) {
    stream = std::make_unique<StreamingDenoiser>(weights, denoiser_options);
  } else {
    offline = std::make_unique<OfflineDenoiser>(weights, denoiser_options);
  }
  EvaluationReport report;
  report.split = split;
  ErrorSums noisy_sums, denoised_sums;
  std::chrono::duration<double, std::milli> network_time{0};
  const int window = data.options().window;
  for (const FieldRun& run : data.runs()) {
    const ObjectGeometry object = ObjectGeometry::FromSamples(
        data.object_mesh(run.object), data.object_samples(run.object), options.num_points);
    const int n = object.size();
    std::vector<TochField> noisy, clean;
    for (const FieldPair& pair : run.frames) {
      noisy.push_back(pair.noisy.ToField(n));
      clean.push_back(pair.clean.ToField(n));
    }
    std::vector<DenoisedField> denoised;
    const auto start = std::chrono::steady_clock::now();
    if (streaming) {
      stream->SetObject(object);
      for (const TochField& field : noisy) denoised.push_back(stream->Step(field));
    } else {
      for (size_t t = 0; t < noisy.size(); t += window) {
        const std::vector<TochField> chunk(noisy.begin() + t,
                                           noisy.begin() + std::min(noisy.size(), t + window));
        for (DenoisedField& f : offline->Run(object, chunk)) denoised.push_back(std::move(f));
      }
    }
    network_time += std::chrono::steady_clock::now() - start;
    for (size_t t = 0; t < noisy.size(); ++t) {
      noisy_sums.Add(noisy[t], clean[t], options.contact_distance);
      denoised_sums.Add(denoised[t].ToField(options.threshold), clean[t], options.contact_distance);
    }
    ++report.num_runs;
    report.num_frames += static_cast<int>(noisy.size());
  }
  report.noisy = noisy_sums.Errors();
  report.denoised = denoised_sums.Errors();
  if (report.num_frames > 0) report.network_ms_per_frame = network_time.count() / report.num_frames;
  return report;
}

}  // namespace toch::filter
