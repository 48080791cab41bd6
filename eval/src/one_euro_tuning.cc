#include "toch/eval/one_euro_tuning.h"

#include <limits>
#include <stdexcept>

#include "toch/core/metrics.h"
#include "toch/replay/recording.h"

namespace toch::eval {

std::vector<filter::OneEuroOptions> OneEuroGrid::Points() const {
  std::vector<filter::OneEuroOptions> grid;
  for (double min_cutoff : min_cutoffs_hz) {
    for (double beta : betas) {
      for (double articulation : articulation_min_cutoffs_hz) {
        grid.push_back({min_cutoff, beta, derivative_cutoff_hz, articulation, adaptation});
      }
    }
  }
  return grid;
}

Status OneEuroGrid::Validate() const {
  if (min_cutoffs_hz.empty()) return Status::Error("OneEuroGrid::min_cutoffs_hz is empty");
  if (betas.empty()) return Status::Error("OneEuroGrid::betas is empty");
  if (articulation_min_cutoffs_hz.empty()) {
    return Status::Error("OneEuroGrid::articulation_min_cutoffs_hz is empty");
  }
  for (const filter::OneEuroOptions& o : Points()) {
    if (Status s = o.Validate(); !s.ok()) return s;
  }
  return Status::Ok();
}

TuningSequence ReadTuningSequence(const HandSet& hands, const std::filesystem::path& recording) {
  replay::Recording r = replay::ReadRecording(recording);
  TuningSequence s;
  s.clean.reserve(r.clean.size());
  for (const transports::FrameMsg& f : r.clean) {
    s.clean.push_back(hands.For(f.hand.side).Pose(f.hand));
  }
  s.noisy = std::move(r.noisy);
  return s;
}

std::vector<HandParams> RunOneEuro(const std::vector<transports::FrameMsg>& noisy,
                                   const filter::OneEuroOptions& options) {
  filter::HandOneEuroFilter one_euro(options);
  std::vector<HandParams> out;
  out.reserve(noisy.size());
  for (const transports::FrameMsg& f : noisy) out.push_back(one_euro.Filter(f.hand, f.t_ns));
  return out;
}

OneEuroChoice TuneOneEuro(const HandSet& hands, const OneEuroGrid& grid,
                          const std::vector<TuningSequence>& sequences, const std::string& source) {
  if (Status s = grid.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (sequences.empty()) throw std::invalid_argument("TuneOneEuro: no tuning sequences");
  for (const TuningSequence& s : sequences) {
    if (s.noisy.size() != s.clean.size()) {
      throw std::invalid_argument("TuneOneEuro: a sequence has " + std::to_string(s.noisy.size()) +
                                  " tracked frames and " + std::to_string(s.clean.size()) +
                                  " clean ones");
    }
  }
  OneEuroChoice best;
  best.source = source;
  double best_mpjpe = std::numeric_limits<double>::infinity();
  for (const filter::OneEuroOptions& options : grid.Points()) {
    double sum = 0.0;
    std::int64_t count = 0;
    for (const TuningSequence& s : sequences) {
      const std::vector<HandParams> filtered = RunOneEuro(s.noisy, options);
      for (std::size_t t = 0; t < filtered.size(); ++t) {
        sum += MpjpeMm(hands.For(filtered[t].side).Pose(filtered[t]).keypoints,
                       s.clean[t].keypoints);
        ++count;
      }
    }
    const double mpjpe = sum / static_cast<double>(std::max<std::int64_t>(count, 1));
    if (mpjpe < best_mpjpe) {
      best_mpjpe = mpjpe;
      best.options = options;
      best.val_mpjpe_mm = mpjpe;
    }
  }
  return best;
}

OneEuroChoice UntunedOneEuro(const OneEuroGrid& grid, const std::string& why) {
  OneEuroChoice c;
  c.options.derivative_cutoff_hz = grid.derivative_cutoff_hz;
  c.options.adaptation = grid.adaptation;
  c.source = "untuned, the filter's defaults: " + why;
  return c;
}

}  // namespace toch::eval
