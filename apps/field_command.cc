#include <chrono>
#include <iostream>
#include <memory>

#include "cli_util.h"
#include "commands.h"
#include "toch/core/mesh_repair.h"

namespace toch::app {
namespace {

struct FieldArgs {
  std::string hand;
  std::string object;
  std::string templ;
  std::string samples;
  int num_points = 2000;
  uint64_t seed = 0;
  double max_dist = FieldOptions{}.max_distance;
  std::string out;
};

void RunField(const FieldArgs& a) {
  const Mesh hand = ReadMeshAsIs(a.hand);
  const Mesh templ = a.templ.empty() ? HandModel::Default().Template() : ReadMeshAsIs(a.templ);
  CheckSameTopology(hand, templ, a.hand);
  const Mesh object = ReadObjectMesh(a.object);
  const SurfaceSamples samples =
      a.samples.empty() ? SampleSurface(object, a.num_points, a.seed) : ReadSamplesCsv(a.samples);

  FieldOptions options;
  options.max_distance = a.max_dist;
  if (Status s = options.Validate(); !s.ok()) throw std::runtime_error(s.message());
  const RayDevice device;
  FieldComputer computer(device, object, hand.faces, templ.vertices, options);
  const auto start = std::chrono::steady_clock::now();
  const TochField field = computer.Compute(samples.points, samples.normals, hand.vertices);
  const std::chrono::duration<double, std::milli> elapsed =
      std::chrono::steady_clock::now() - start;
  WriteFieldCsv(a.out, samples, field);
  std::cout << "wrote " << a.out << ": " << field.size() << " points, "
            << field.num_correspondences() << " with a correspondence, field in " << elapsed.count()
            << " ms\n";
}

}  // namespace

void RegisterFieldCommand(CLI::App& app) {
  auto args = std::make_shared<FieldArgs>();
  auto* cmd = app.add_subcommand(
      "field", "Compute the TOCH field of one hand and one object (Algorithm 1) into a CSV.");
  cmd->add_option("--hand", args->hand, "posed hand mesh with the template's topology")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--object", args->object, "object mesh (.obj/.ply), same frame as the hand")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--template", args->templ,
                  "canonical template in which y is expressed (default: the embedded hand's)")
      ->check(CLI::ExistingFile);
  auto* samples = cmd->add_option("--samples", args->samples, "CSV of x,y,z,nx,ny,nz object points")
                      ->check(CLI::ExistingFile);
  auto* num =
      cmd->add_option("--num-points", args->num_points, "number of area-uniform object samples")
          ->capture_default_str()
          ->check(CLI::PositiveNumber);
  auto* seed = cmd->add_option("--seed", args->seed, "sampling seed")->capture_default_str();
  samples->excludes(num)->excludes(seed);
  cmd->add_option("--max-dist", args->max_dist, "cut-off distance d, metres")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--out", args->out, "output CSV x,y,z,nx,ny,nz,c,d,yx,yy,yz")->required();
  cmd->callback([args] { RunField(*args); });
}

}  // namespace toch::app
