#include "toch/training/recording_fields.h"

#include <cmath>
#include <optional>
#include <random>
#include <stdexcept>
#include <utility>

#include "toch/core/mesh.h"
#include "toch/core/object_frame.h"
#include "toch/replay/dataset.h"
#include "toch/replay/recording.h"
#include "toch/service/wire.h"

namespace toch::training {

namespace fs = std::filesystem;

Status RecordingFieldsOptions::Validate() const {
  if (max_sequences < 0) {
    return ViolatedConstraint("RecordingFieldsOptions::max_sequences", max_sequences, ">= 0");
  }
  if (!(std::isfinite(noise_scale_min) && noise_scale_min >= 0.0)) {
    return ViolatedConstraint("RecordingFieldsOptions::noise_scale_min", noise_scale_min,
                              "finite and >= 0");
  }
  if (!(std::isfinite(noise_scale_max) && noise_scale_max >= noise_scale_min)) {
    return ViolatedConstraint("RecordingFieldsOptions::noise_scale_max", noise_scale_max,
                              "finite and >= noise_scale_min");
  }
  for (const auto& [set, smoothing] : input_smoothing) {
    if (Status s = smoothing.Validate(); !s.ok()) {
      return Status::Error("input_smoothing of " + set + ": " + s.message());
    }
  }
  return fields.Validate();
}

HandParams ScaledNoise(const HandParams& clean, const HandParams& noisy, double scale) {
  HandParams out = noisy;
  const auto scale_each = [scale](const auto& c, auto& n) {
    for (size_t i = 0; i < n.size(); ++i) n[i] = c[i] + scale * (n[i] - c[i]);
  };
  scale_each(clean.pose, out.pose);
  scale_each(clean.betas, out.betas);
  scale_each(clean.trans, out.trans);
  return out;
}

std::string JoinSets(const std::vector<std::string>& sets) {
  std::string out;
  for (const std::string& set : sets) out += (out.empty() ? "" : "+") + set;
  return out;
}

namespace {

/// One recording's clean and noisy streams, the noisy hand's noise scaled by `*noise_scale` and
/// then smoothed by `*smoothing`, each where it is not null.
filter::TrackedSequence ToSequence(const replay::Recording& rec, const HandModel& model,
                                   const double* noise_scale,
                                   const filter::OneEuroOptions* smoothing) {
  filter::TrackedSequence sequence;
  std::optional<filter::HandOneEuroFilter> smoother;
  if (smoothing) smoother.emplace(*smoothing);
  for (size_t i = 0; i < rec.clean.size() && i < rec.noisy.size(); ++i) {
    const filter::StreamFrame clean = service::ToStreamFrame(rec.clean[i]);
    sequence.clean.push_back({clean.hand, clean.T_world_object});
    filter::StreamFrame noisy = service::ToStreamFrame(rec.noisy[i]);
    if (noise_scale) noisy.hand = ScaledNoise(clean.hand, noisy.hand, *noise_scale);
    if (!smoother) {
      sequence.noisy.push_back({noisy.hand, noisy.T_world_object});
      continue;
    }
    // As the refiner does: the right hand in the object's frame through the filter, then back
    // to the world.
    const ObjectFrame object_frame(noisy.hand.side, noisy.T_world_object);
    const HandParams smoothed =
        smoother->Filter(object_frame.HandToObject(model, noisy.hand), noisy.t_ns);
    sequence.noisy.push_back({object_frame.HandToWorld(model, smoothed), noisy.T_world_object});
  }
  return sequence;
}

}  // namespace

filter::FieldDataset LoadRecordingFields(const RecordingFieldsOptions& options,
                                         const HandModel& model, const std::string& split,
                                         const std::vector<std::string>& sets, bool scale_noise,
                                         const LoadProgress& progress) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  std::vector<std::pair<std::string, fs::path>> files;
  for (const std::string& set : sets) {
    const fs::path dir = options.data_dir / split / set;
    std::vector<fs::path> found = replay::RecordingsIn(dir, options.max_sequences);
    if (found.empty()) {
      throw std::runtime_error("no recordings at '" + dir.string() + "' (run `toch synth` first)");
    }
    for (fs::path& file : found) files.emplace_back(set, std::move(file));
  }
  filter::FieldDataset data(options.fields, model);
  std::map<std::string, int> objects;
  const bool scaled =
      scale_noise && (options.noise_scale_min != 1.0 || options.noise_scale_max != 1.0);
  std::mt19937_64 scale_rng(options.noise_scale_seed);
  std::uniform_real_distribution<double> scale_draw(options.noise_scale_min,
                                                    options.noise_scale_max);
  const long total = static_cast<long>(files.size());
  long done = 0;
  for (const auto& [set, file] : files) {
    const double noise_scale = scaled ? scale_draw(scale_rng) : 1.0;
    const replay::Recording rec = replay::ReadRecording(file);
    const std::string& mesh_path = rec.header.object_mesh;
    auto it = objects.find(mesh_path);
    if (it == objects.end()) {
      const Mesh mesh = ReadMesh(options.data_dir / mesh_path);
      it = objects.emplace(mesh_path, data.AddObject(rec.header.object_id, mesh)).first;
    }
    const auto smoothing = options.input_smoothing.find(set);
    filter::TrackedSequence sequence =
        ToSequence(rec, model, scaled ? &noise_scale : nullptr,
                   smoothing == options.input_smoothing.end() ? nullptr : &smoothing->second);
    sequence.name = set + "/" + file.stem().string();
    sequence.object = it->second;
    data.AddSequence(sequence);
    if (progress) progress(++done, total);
  }
  return data;
}

}  // namespace toch::training
