// `toch refine-offline`: TOCH's offline refinement of one recording (filter/offline.h). The
// recording's `noisy` stream is refined as a whole sequence; the output is the same recording
// with `noisy` replaced by the refined frames, `clean` kept as the ground truth, and the method
// in the header's `source`.

#include <chrono>
#include <iostream>
#include <memory>
#include <sstream>

#include "cli_util.h"
#include "commands.h"
#include "offline_cli.h"
#include "offline_config.h"
#include "toch/core/sampling.h"

namespace toch::app {
namespace {

namespace fs = std::filesystem;

struct RefineOfflineArgs {
  std::string input;
  std::string output;
  std::string config = "configs/offline.yaml";
  std::string data_dir;
  std::string object;
  HandPaths hand;
};

/// What the header's `source` records: the method, its settings and the input's provenance.
std::string Provenance(const filter::OfflineOptions& o, const replay::RecordingHeader& input) {
  std::ostringstream out;
  out << "toch refine-offline " << TOCH_VERSION << " (TOCH offline: ";
  if (o.first_pass) {
    out << "first pass the causal refiner, weights "
        << o.first_pass->refiner.streaming_weights.string() << ", ";
  }
  if (o.denoise) {
    out << "denoiser windows " << o.window << "/" << o.stride << " "
        << filter::WindowBlendName(o.blend) << ", ";
  } else {
    out << "no denoiser, ";
  }
  out << "batch fit ";
  if (o.fit.window == 0) {
    out << "joint";
  } else {
    out << "windows " << o.fit.window << "/" << o.fit.stride;
  }
  if (o.denoise) out << ", weights " << o.weights.string();
  out << ") of noise set '" << input.noise_set << "'";
  if (!input.source.empty()) out << " from: " << input.source;
  return out.str();
}

void RunRefineOffline(const RefineOfflineArgs& a) {
  const OfflineConfig config = LoadOfflineConfig(a.config);
  RequireWeights(config.options.weights, a.config, "model.weights");
  if (config.options.first_pass) {
    RequireWeights(config.options.first_pass->refiner.streaming_weights, a.config,
                   "model.streaming of first_pass.config");
  }
  const replay::Recording input = replay::ReadRecording(a.input);
  if (input.noisy.empty()) throw std::runtime_error(a.input + ": the recording has no frames");
  const Mesh object = ReadRecordingObject(input.header, a.input, a.data_dir, a.object);
  const SurfaceSamples samples = SampleSurface(object, config.num_points, config.sample_seed);

  const HandSet hands = LoadHands(a.hand, config.hand);
  const RayDevice device;
  OfflineProgressBars bars;
  const auto start = std::chrono::steady_clock::now();
  const filter::OfflineResult result =
      filter::RefineOffline(hands, device, object, samples,
                            TrackedFrames(input.noisy), config.options, bars.Callback());
  bars.Finish();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  replay::Recording output = input;
  for (size_t i = 0; i < output.noisy.size(); ++i) output.noisy[i].hand = result.hands[i];
  output.header.source = Provenance(config.options, input.header);
  if (fs::path(a.output).has_parent_path())
    fs::create_directories(fs::path(a.output).parent_path());
  replay::WriteRecording(a.output, output);

  const double frames = static_cast<double>(input.noisy.size());
  std::cout << "wrote " << a.output << ": " << input.noisy.size() << " frames in " << seconds
            << " s (" << frames / seconds << " frames/s; first pass "
            << 1e-9 * result.times.first_pass_ns << " s, field " << 1e-9 * result.times.field_ns
            << " s, denoiser " << 1e-9 * result.times.network_ns << " s over "
            << result.windows.size() << " windows, fit " << 1e-9 * result.times.fit_ns << " s, "
            << result.fit.iterations << " iterations over " << result.fit.num_problems
            << " problems)\n";
  if (!result.fit.usable) {
    std::cout << "the fit failed (" << result.fit.message
              << "): the tracker's frames were written unchanged\n";
  }
}

}  // namespace

void RegisterRefineOfflineCommand(CLI::App& app) {
  auto args = std::make_shared<RefineOfflineArgs>();
  auto* cmd = app.add_subcommand(
      "refine-offline",
      "Refine a whole recording offline (TOCH: the causal refiner, then a batch fit of the whole "
      "sequence).");
  cmd->add_option("recording", args->input, "input recording (.tochrec)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->output,
                  "output recording: the input with its noisy stream refined. Its object_mesh "
                  "is kept, relative to the dataset root: write it inside the same dataset (as "
                  "ROOT/<split>/<set>/NAME.tochrec) to keep it playable")
      ->required();
  cmd->add_option("--config", args->config, "offline config (YAML)")->capture_default_str();
  cmd->add_option("--data-dir", args->data_dir,
                  "dataset root of the recording's object_mesh (default: three levels above "
                  "the recording, toch synth's layout)");
  cmd->add_option("--object", args->object, "the object's mesh, instead of the header's")
      ->check(CLI::ExistingFile);
  AddHandOptions(*cmd, args->hand);
  cmd->callback([args] { RunRefineOffline(*args); });
}

}  // namespace toch::app
