// `toch transfer`: grasp transfer (TOCH §4.5, filter/offline.h). The source recording's fields
// are encoded at the source object's points, decoded at the target object's points, and the hand
// is fitted to the target. The output is a playable recording against the target object.

#include <iostream>
#include <memory>
#include <sstream>

#include "cli_util.h"
#include "commands.h"
#include "offline_cli.h"
#include "offline_config.h"
#include "toch/core/mesh_repair.h"
#include "toch/core/metrics.h"
#include "toch/core/sampling.h"

namespace toch::app {
namespace {

namespace fs = std::filesystem;

struct TransferArgs {
  std::string source;
  std::string target;
  std::string output;
  std::string config = "configs/offline.yaml";
  std::string data_dir;
  std::string source_object;
  HandPaths hand;
};

void RunTransfer(const TransferArgs& a) {
  // A transfer encodes the source's fields and decodes them at the target's points: it always
  // denoises, and has no first pass (the hand is refined against the target, not the source).
  OfflineConfig config = LoadOfflineConfig(a.config, FirstPassSource::kNone);
  config.options.fit.penetration_weight = config.transfer_penetration_weight;
  config.options.denoise = true;
  RequireWeights(config.options.weights, a.config, "model.weights");
  const replay::Recording input = replay::ReadRecording(a.source);
  if (input.clean.empty()) throw std::runtime_error(a.source + ": the recording has no frames");
  const Mesh source = ReadRecordingObject(input.header, a.source, a.data_dir, a.source_object);
  const Mesh target = ReadObjectMesh(a.target);
  const std::vector<transports::FrameMsg>& stream =
      config.transfer_stream == "clean" ? input.clean : input.noisy;

  const HandSet hands = LoadHands(a.hand, config.hand);
  const RayDevice device;
  OfflineProgressBars bars;
  const filter::TransferResult result = filter::TransferGrasp(
      hands, device, source,
      SampleSurface(source, config.num_points, config.sample_seed), TrackedFrames(stream), target,
      SampleSurface(target, config.num_points, config.sample_seed), config.options,
      bars.Callback());
  bars.Finish();

  // The target mesh goes next to the output, which is its own dataset root.
  const fs::path out(a.output);
  const std::string target_id = fs::path(a.target).stem().string();
  const fs::path mesh_dir = (out.has_parent_path() ? out.parent_path() : fs::path(".")) / "objects";
  fs::create_directories(mesh_dir);
  WriteMesh(mesh_dir / (target_id + ".ply"), target);

  replay::Recording output;
  output.header = input.header;
  output.header.object_id = target_id;
  output.header.object_mesh = "objects/" + target_id + ".ply";
  output.header.object_num_vertices = target.num_vertices();
  output.header.object_num_faces = target.num_faces();
  output.header.noise_set = "transfer";
  std::ostringstream source_note;
  source_note << "toch transfer " << TOCH_VERSION << " (TOCH grasp transfer from object '"
              << input.header.object_id << "', its " << config.transfer_stream
              << " stream; weights " << config.options.weights.string() << ")";
  if (!input.header.source.empty()) source_note << " of: " << input.header.source;
  output.header.source = source_note.str();
  for (size_t i = 0; i < stream.size(); ++i) {
    transports::FrameMsg frame = stream[i];
    frame.hand = result.hands[i];
    frame.object.id = target_id;
    output.clean.push_back(frame);
    output.noisy.push_back(frame);
  }
  replay::WriteRecording(out, output);

  double ciou = 0.0;
  int with_contact = 0;
  for (size_t i = 0; i < result.fitted.size(); ++i) {
    if (const auto iou = ContactIouPercent(ContactMap(result.fitted[i]),
                                           ContactMap(result.decoded[i].ToField()))) {
      ciou += *iou;
      ++with_contact;
    }
  }
  std::cout << "wrote " << a.output << " and " << (mesh_dir / (target_id + ".ply")).string() << ": "
            << stream.size() << " frames; C-IoU of the fitted hand against the decoded "
            << "field " << (with_contact > 0 ? ciou / with_contact : 0.0) << " % over "
            << with_contact << " frames with contact; " << 1e-9 * result.times.total_ns << " s\n";
  if (!result.fit.usable) {
    std::cout << "the fit failed (" << result.fit.message
              << "): the source's hands were written unchanged\n";
  }
}

}  // namespace

void RegisterTransferCommand(CLI::App& app) {
  auto args = std::make_shared<TransferArgs>();
  auto* cmd = app.add_subcommand(
      "transfer",
      "Transfer a recorded grasp to another object (TOCH §4.5): encode the source's "
      "fields, decode them at the target's points, fit the hand to the target.");
  cmd->add_option("--source", args->source, "source recording (.tochrec)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--target-object", args->target,
                  "target object mesh (.obj/.ply, closed, in the source object's frame)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->output,
                  "output recording against the target; the target mesh is written to "
                  "objects/<name>.ply beside it (the output's folder is its dataset root), and "
                  "both streams hold the transferred hands")
      ->required();
  cmd->add_option("--config", args->config, "offline config (YAML)")->capture_default_str();
  AddHandOptions(*cmd, args->hand);
  cmd->add_option("--data-dir", args->data_dir,
                  "dataset root of the source's object_mesh (default: three levels above the "
                  "recording)");
  cmd->add_option("--source-object", args->source_object,
                  "the source object's mesh, instead of the header's")
      ->check(CLI::ExistingFile);
  cmd->callback([args] { RunTransfer(*args); });
}

}  // namespace toch::app
