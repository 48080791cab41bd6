#pragma once

/// The quality benchmark's runner (docs/EVAL.md): tunes the One Euro baseline on validation
/// recordings (one_euro_tuning.h), runs every method on the same recordings and scores each
/// against the recording's clean stream (replay/evaluation.h), into an `EvalReport`.
///
///   raw              the tracked stream as the tracker reported it;
///   one_euro         the One Euro filter on the hand parameters, tuned on each set's validation
///                    recordings (the best a user who knows the tracker's noise can do);
///   one_euro_pooled  the same filter with one setting tuned on every set's validation
///                    recordings together (what a user would deploy);
///   one_euro_adaptive  the same, its cut-offs adapting to each stream's own jitter (one_euro.h),
///                    tuned once on every set's validation recordings together;
///   fit_only         `stream`'s refiner with the denoiser replaced by the observed (smoothed)
///                    field (`RefinerOptions::denoise` false): the fit without the learned prior;
///   stream           the online `filter::Refiner`, lookahead 0, with `EvalOptions::refiner`;
///   offline          `filter::OfflineRefiner` with `EvalOptions::offline`: as shipped, a first
///                    pass of `stream`'s refiner, then the batch fit of the whole sequence.
///
/// `stream` and `fit_only` run `EvalOptions::refiner` unchanged on every set: the settings of the
/// service that ships, with no knowledge of the set's noise.
///
/// Every method sees one recording at a time from a fresh state. The hand model is the caller's:
/// it poses every hand the methods return, the clean ones included, and drives the refiners.
/// Each recording's object mesh is read once, repaired as `toch refine` repairs a registered mesh
/// (`PrepareObjectMesh`), and sampled as the refiner and the offline refinement sample it.
///
/// Deterministic for a given input: the methods run on one thread, one after another.

#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/hand_set.h"
#include "toch/core/status.h"
#include "toch/eval/one_euro_tuning.h"
#include "toch/eval/results.h"
#include "toch/eval/sequences.h"
#include "toch/filter/offline.h"
#include "toch/filter/refiner.h"
#include "toch/replay/evaluation.h"

namespace toch::eval {

struct EvalOptions {
  /// `stream`'s and `fit_only`'s refiner (`toch eval` reads configs/live.yaml); `lookahead` must
  /// be 0.
  filter::RefinerOptions refiner;
  /// Object samples of the refiner's fields, drawn once per object with `sample_seed`.
  int num_points = 2000;
  std::uint64_t sample_seed = 0;
  /// The scoring (metrics' options, contact samples).
  replay::SequenceScoreOptions score;
  /// The One Euro baselines' grid (its `adaptation` unset).
  OneEuroGrid one_euro;
  /// `one_euro_adaptive`'s reference noises: its grid is `one_euro`'s with this adaptation.
  filter::OneEuroOptions::NoiseAdaptation one_euro_adaptation;
  /// The offline method; empty: `offline` is missing (`EvalInputs::missing` says why).
  std::optional<filter::OfflineOptions> offline;
  /// Object samples of the offline refinement's fields, drawn with `offline_sample_seed`.
  int offline_num_points = 2000;
  std::uint64_t offline_sample_seed = 0;

  /// Ok, or the first rule broken, the nested options included.
  Status Validate() const;
};

struct EvalInputs {
  /// The noise sets and their recordings (sequences.h).
  SequenceList sequences;
  /// Validation recordings by set for the One Euro tuning; a set without any keeps the filter's
  /// defaults, and the report says so.
  std::map<std::string, std::vector<std::filesystem::path>> tuning;
  /// The split the tuning recordings come from, for the report ("val").
  std::string tuning_split = "val";
  /// Methods that cannot run, with the reason (their weights do not exist, say): they are
  /// reported as missing.
  std::map<std::string, std::string> missing;
};

/// Told of progress: `stage` ("one_euro tuning": each set, then every set together; "eval"), items
/// done of `total`, and what was just done.
using EvalProgress =
    std::function<void(const std::string& stage, long done, long total, const std::string& item)>;

/// Runs the benchmark. Throws `std::invalid_argument` for invalid options or no sequences, and
/// `std::runtime_error` for an unreadable recording or a missing object mesh, naming the file.
/// Precondition: `model` outlives the call.
EvalReport Evaluate(const HandSet& hands, const EvalOptions& options, const EvalInputs& inputs,
                    const EvalProgress& progress = {});

}  // namespace toch::eval
