#include <iomanip>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "toch/core/mesh_repair.h"
#include "toch/core/metrics.h"

namespace toch::app {
namespace {

struct MetricsArgs {
  std::string hand;
  std::string object;
  std::string gt_hand;
  double voxel_mm = 1.0;
  int num_points = 2000;
  uint64_t seed = 0;
  bool json = false;
};

/// The contact map of `hand` on `samples`: the field with the hand as its own template.
std::vector<uint8_t> ContactOf(const RayDevice& device, const Mesh& object, const Mesh& hand,
                               const SurfaceSamples& samples) {
  FieldComputer computer(device, object, hand.faces, hand.vertices);
  return ContactMap(computer.Compute(samples.points, samples.normals, hand.vertices));
}

void RunMetrics(const MetricsArgs& a) {
  const Mesh hand = ReadMeshAsIs(a.hand);
  const Mesh object = ReadObjectMesh(a.object);
  const RayDevice device;
  const RayScene object_scene(device, object);
  const RayScene hand_scene(device, hand);
  IntersectionVolumeOptions iv_options;
  iv_options.voxel_size_m = a.voxel_mm * 1e-3;
  const SurfaceSamples samples = SampleSurface(object, a.num_points, a.seed);

  nlohmann::json out;
  out["iv_cm3"] = IntersectionVolumeCm3(object_scene, hand_scene, iv_options);
  const PenetrationDepth pen = ComputePenetrationDepth(hand.vertices, object_scene);
  out["pen_max_mm"] = pen.max_mm;
  out["pen_mean_mm"] = pen.mean_mm;
  out["penetrating_vertices"] = pen.num_penetrating;
  const std::vector<uint8_t> contact = ContactOf(device, object, hand, samples);
  int num_contact = 0;
  for (uint8_t c : contact) num_contact += c;
  out["contact_points"] = num_contact;
  out["num_points"] = a.num_points;
  out["voxel_mm"] = a.voxel_mm;
  if (!a.gt_hand.empty()) {
    const Mesh gt = ReadMeshAsIs(a.gt_hand);
    CheckSameTopology(hand, gt, a.hand);
    out["mpvpe_mm"] = MpvpeMm(hand.vertices, gt.vertices);
    const auto iou = ContactIouPercent(contact, ContactOf(device, object, gt, samples));
    out["ciou_pct"] = iou ? nlohmann::json(*iou) : nlohmann::json(nullptr);
  }
  if (a.json) {
    std::cout << out.dump(2) << "\n";
    return;
  }
  for (const auto& [key, value] : out.items()) {
    std::cout << std::left << std::setw(22) << key << value << "\n";
  }
}

}  // namespace

void RegisterMetricsCommand(CLI::App& app) {
  auto args = std::make_shared<MetricsArgs>();
  auto* cmd = app.add_subcommand(
      "metrics", "Score one hand against one object: intersection volume, penetration, contact.");
  cmd->add_option("--hand", args->hand, "hand mesh (closed, e.g. from `toch hand export`)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--object", args->object, "object mesh (closed), same frame as the hand")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--gt-hand", args->gt_hand,
                  "ground-truth hand with the same topology: adds MPVPE and contact IoU")
      ->check(CLI::ExistingFile);
  cmd->add_option("--voxel-mm", args->voxel_mm, "voxel pitch of the intersection volume, mm")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--num-points", args->num_points, "object samples for the contact map")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed, "sampling seed")->capture_default_str();
  cmd->add_flag("--json", args->json, "print JSON instead of a table");
  cmd->callback([args] { RunMetrics(*args); });
}

}  // namespace toch::app
