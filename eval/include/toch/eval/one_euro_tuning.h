#pragma once

/// The One Euro baseline's tuning (docs/EVAL.md, "One Euro tuning"): every point of a grid over
/// `min_cutoff_hz` × `beta` × `articulation_min_cutoff_hz` is run on validation sequences, and
/// the point with the lowest MPJPE (21 keypoints, mm, every frame pooled over the sequences) is
/// kept; ties keep the first point in grid order (`min_cutoff_hz` outermost, then `beta`, then the
/// fingers' cut-off).
///
/// The filter runs on the hand parameters as the tracker reported them, in the tracker's world
/// frame (filter/one_euro.h), timed by each frame's `t_ns`.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/hand_set.h"
#include "toch/core/status.h"
#include "toch/filter/one_euro.h"
#include "toch/transports/messages.h"

namespace toch::eval {

/// The grid. Units: Hz for the cut-offs, s/m and s/rad for `beta`.
struct OneEuroGrid {
  std::vector<double> min_cutoffs_hz = {0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0};
  std::vector<double> betas = {0.0, 0.1, 1.0, 10.0, 100.0};
  /// The finger joints' own cut-off at rest; 0: `min_cutoff_hz`.
  std::vector<double> articulation_min_cutoffs_hz = {0.0, 1.0, 2.0, 4.0, 8.0, 16.0};
  double derivative_cutoff_hz = 1.0;
  /// With a value, every point's cut-offs adapt to the stream's jitter (one_euro.h): the cut-offs
  /// of the grid are those at the adaptation's reference noise.
  std::optional<filter::OneEuroOptions::NoiseAdaptation> adaptation;

  /// Every point, `min_cutoff_hz` outermost, then `beta`, then the fingers' cut-off.
  std::vector<filter::OneEuroOptions> Points() const;
  /// Ok, or the first rule broken: an axis is empty, or a point is not a valid filter.
  Status Validate() const;
};

/// The One Euro filter's parameters chosen for a set.
struct OneEuroChoice {
  /// The chosen filter: a point of the grid, or the filter's defaults when untuned.
  filter::OneEuroOptions options;
  /// The validation MPJPE of the choice, mm; `std::nullopt` when untuned.
  std::optional<double> val_mpjpe_mm;
  /// Where the choice comes from ("val/T0.01, 10 sequences" or why untuned).
  std::string source;
};

/// One validation sequence: the tracked frames and the clean hands posed, frame for frame.
struct TuningSequence {
  std::vector<transports::FrameMsg> noisy;
  std::vector<PosedHand> clean;
};

/// Reads a recording (`.tochrec`) as a tuning sequence, its clean hands posed by the model of their side in `hands`. Throws
/// `std::runtime_error` for an unreadable recording.
TuningSequence ReadTuningSequence(const HandSet& hands, const std::filesystem::path& recording);

/// The filter `options` run over `noisy`, one hand per frame.
std::vector<HandParams> RunOneEuro(const std::vector<transports::FrameMsg>& noisy,
                                   const filter::OneEuroOptions& options);

/// The grid point with the lowest MPJPE over `sequences` (see above), with `source` as its
/// origin. Throws `std::invalid_argument` for an invalid grid, no sequences, or a sequence whose
/// streams differ in length.
OneEuroChoice TuneOneEuro(const HandSet& hands, const OneEuroGrid& grid,
                          const std::vector<TuningSequence>& sequences, const std::string& source);

/// The filter's defaults (1 Hz, beta 0, one cut-off; the grid's `derivative_cutoff_hz`), for a
/// set without validation sequences: `why` says so in `source`.
OneEuroChoice UntunedOneEuro(const OneEuroGrid& grid, const std::string& why);

}  // namespace toch::eval
