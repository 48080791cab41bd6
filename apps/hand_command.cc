#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <iostream>
#include <memory>
#include <vector>

#include "cli_util.h"
#include "commands.h"

extern char** environ;

namespace toch::app {
namespace {

struct ExportArgs {
  std::string params;
  std::string model;
  std::string out;
};

void RunExport(const ExportArgs& a) {
  const HandModel model = LoadModel(a.model);
  const Mesh mesh =
      a.params.empty() ? model.Template(Side::kRight) : model.PosedMesh(ReadParamsJson(a.params));
  WriteMesh(a.out, mesh);
  std::cout << "wrote " << a.out << " (" << mesh.num_vertices() << " vertices, " << mesh.num_faces()
            << " faces)\n";
}

struct ImportArgs {
  std::string pkl;
  std::string out;
  std::string side;
};

/// The importer script: beside an installed binary (`../share/toch/scripts`), else in the source
/// tree this binary was built from.
std::filesystem::path ImporterScript() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const auto installed = exe.parent_path().parent_path() / "share/toch/scripts/import_mano.py";
    if (std::filesystem::exists(installed)) return installed;
  }
  return std::filesystem::path(TOCH_SOURCE_SCRIPTS_DIR) / "import_mano.py";
}

void RunImport(const ImportArgs& a) {
  const char* python_env = std::getenv("TOCH_PYTHON");
  const std::string python = python_env ? python_env : "/usr/bin/python3";
  const std::string script = ImporterScript().string();
  std::vector<std::string> args = {python, script, a.pkl, "--out", a.out};
  if (!a.side.empty()) args.insert(args.end(), {"--side", a.side});
  std::vector<char*> argv;
  for (auto& s : args) argv.push_back(s.data());
  argv.push_back(nullptr);
  pid_t pid;
  if (posix_spawn(&pid, python.c_str(), nullptr, nullptr, argv.data(), environ) != 0) {
    throw std::runtime_error("cannot run " + python +
                             " (set TOCH_PYTHON to a Python 3 with numpy and scipy)");
  }
  int status = 0;
  waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    throw std::runtime_error("import of " + a.pkl + " failed (see the message above)");
  }
  const HandModel model = HandModel::FromFile(a.out);
  std::cout << "imported " << a.pkl << " -> " << a.out << ": " << model.num_vertices()
            << " vertices, " << model.data().faces.rows() << " faces, pose correctives "
            << (model.data().posedirs.size() ? "yes" : "no") << "\n";
}

}  // namespace

void RegisterHandCommand(CLI::App& app) {
  auto* hand = app.add_subcommand("hand", "Export the posed hand, or import a MANO model.");
  hand->require_subcommand(1);

  auto export_args = std::make_shared<ExportArgs>();
  auto* exp = hand->add_subcommand(
      "export", "Write the posed hand as a mesh with the template's vertex and face order.");
  exp->add_option("--params", export_args->params,
                  "JSON {\"pose\":[48], \"betas\":[10], \"trans\":[3], \"side\":\"right\"}; "
                  "without it, the canonical template")
      ->check(CLI::ExistingFile);
  exp->add_option("--model", export_args->model, ".tochhand model file (default: embedded hand)")
      ->check(CLI::ExistingFile);
  exp->add_option("--out", export_args->out, "output mesh (.obj or .ply)")->required();
  exp->callback([export_args] { RunExport(*export_args); });

  auto import_args = std::make_shared<ImportArgs>();
  auto* imp = hand->add_subcommand(
      "import-mano",
      "Convert your own licensed MANO_RIGHT.pkl or MANO_LEFT.pkl, as MPI distributes them, into a "
      ".tochhand file (MANO is never shipped). Use it with --hand (right) or --hand-left (left).");
  imp->add_option("pkl", import_args->pkl, "MANO_RIGHT.pkl or MANO_LEFT.pkl")
      ->required()
      ->check(CLI::ExistingFile);
  imp->add_option("--out", import_args->out, "output .tochhand file")->required();
  imp->add_option("--side", import_args->side,
                  "the side the file describes (default: read from its geometry; checked when "
                  "given)")
      ->check(CLI::IsMember({"right", "left"}));
  imp->callback([import_args] { RunImport(*import_args); });
}

}  // namespace toch::app
