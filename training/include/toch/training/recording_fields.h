#pragma once

/// The denoiser's training data from `toch synth` recordings: the TOCH fields of a split's noise
/// sets (`<data_dir>/<split>/<set>/*.tochrec`, docs/DATA.md), pooled into one
/// `filter::FieldDataset`.
///
/// Each recording gives one sequence of clean and noisy hands on its object. On the way in, the
/// noisy hand may be changed the way the network will see it in use:
///
/// - **noise scale**: the noisy hand's deviation from the clean hand, per coordinate of the
///   pose, shape and translation, times a scale `k`: `clean + k · (noisy − clean)`. The
///   synthetic noise is added to these coordinates, so this is the same noise, `k` times as
///   strong. With a range, each recording draws its own `k`, uniformly, from a generator seeded
///   by `noise_scale_seed`, in the order the recordings are read.
/// - **input smoothing**: per noise set, a One Euro filter on the (scaled) noisy hand in the
///   object's frame, before its field is computed, as the refiner's `smoothing` does
///   (filter/refiner.h).
///
/// Units: metres and radians, as the recordings. Recordings are read in order of the sets
/// named, each set's by name, so the same options give the same dataset.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/hand_params.h"
#include "toch/core/status.h"
#include "toch/filter/field_dataset.h"
#include "toch/filter/one_euro.h"

namespace toch::training {

struct RecordingFieldsOptions {
  /// The dataset root: `objects/` and the split folders (`toch synth --out`).
  std::filesystem::path data_dir = "data/synth";
  /// At most this many recordings of each set, the first by name (0: all).
  int max_sequences = 0;
  /// The noise scale's range `[noise_scale_min, noise_scale_max]`; equal bounds give every
  /// recording that one scale, and 1 leaves the noise as recorded. Applied only where
  /// `LoadRecordingFields` is asked to scale (the train split).
  double noise_scale_min = 1.0;
  double noise_scale_max = 1.0;
  /// Seed of the per-recording draw of the scale.
  std::uint64_t noise_scale_seed = 0;
  /// Per noise set, the One Euro filter on the noisy hand; a set not named is not smoothed.
  std::map<std::string, filter::OneEuroOptions> input_smoothing;
  /// Of the fields themselves: samples per object, cut-off distance, windows.
  filter::FieldDatasetOptions fields;

  /// `max_sequences >= 0`; `0 <= noise_scale_min <= noise_scale_max`, finite; every smoothing
  /// and the field options valid.
  Status Validate() const;
};

/// `clean + scale · (noisy − clean)` per coordinate of `pose`, `betas` and `trans`; the rest
/// (side, timestamps) is `noisy`'s. Precondition: both hands have the same array sizes.
HandParams ScaledNoise(const HandParams& clean, const HandParams& noisy, double scale);

/// Told after each recording read: recordings done, and their total.
using LoadProgress = std::function<void(long done, long total)>;

/// The fields of every recording of `<data_dir>/<split>/<set>/` for each of `sets`, in one
/// dataset on `model`'s template, each object mesh read from `data_dir` once. `scale_noise`:
/// whether the noise scale applies (the train split); the smoothing applies on every split.
/// Throws `std::invalid_argument` for invalid options, and `std::runtime_error` naming the
/// folder for a set without recordings (the fix: run `toch synth`), or naming the file for an
/// unreadable recording or mesh.
filter::FieldDataset LoadRecordingFields(const RecordingFieldsOptions& options,
                                         const HandModel& model, const std::string& split,
                                         const std::vector<std::string>& sets, bool scale_noise,
                                         const LoadProgress& progress = {});

/// `a+b+c`: how the logs and the model card name a pool of noise sets.
std::string JoinSets(const std::vector<std::string>& sets);

}  // namespace toch::training
