#include "cli_util.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace toch::app {
namespace {

template <size_t N>
void ReadArray(const nlohmann::json& j, const char* key, std::array<double, N>& out,
               const std::string& origin) {
  if (!j.contains(key)) return;
  const auto& a = j.at(key);
  if (!a.is_array() || a.size() != N) {
    throw std::runtime_error(origin + ": \"" + key + "\" must be an array of " + std::to_string(N) +
                             " numbers");
  }
  for (size_t i = 0; i < N; ++i) {
    if (!a[i].is_number() || !std::isfinite(a[i].get<double>())) {
      throw std::runtime_error(origin + ": \"" + key + "\"[" + std::to_string(i) +
                               "] is not a finite number");
    }
    out[i] = a[i].get<double>();
  }
}

}  // namespace

std::optional<std::string> MissingWeightsReason(const std::filesystem::path& weights,
                                                const std::string& key) {
  if (std::filesystem::is_regular_file(weights)) return std::nullopt;
  std::string reason =
      "the denoiser's weights '" + weights.string() + "' do not exist (key " + key + ")";
  if (weights.is_relative()) {
    reason += "; relative paths are read from the current folder '" +
              std::filesystem::current_path().string() +
              "': run from the repository root, where models/ holds the shipped weights, or set " +
              key + " to the file's path";
  } else {
    reason += "; set " + key + " to an existing weights file";
  }
  return reason;
}

void RequireWeights(const std::filesystem::path& weights, const std::string& config,
                    const std::string& key) {
  if (auto reason = MissingWeightsReason(weights, key)) {
    throw std::runtime_error(config + ": " + *reason);
  }
}

HandParams ReadParamsJson(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot open the params file");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::parse_error& e) {
    throw std::runtime_error(path.string() + ": not valid JSON: " + e.what());
  }
  if (!j.is_object()) throw std::runtime_error(path.string() + ": expected a JSON object");
  for (const auto& [key, value] : j.items()) {
    if (key != "pose" && key != "betas" && key != "trans" && key != "side") {
      throw std::runtime_error(path.string() + ": unknown key \"" + key +
                               "\" (expected pose, betas, trans, side)");
    }
  }
  HandParams p;
  ReadArray(j, "pose", p.pose, path.string());
  ReadArray(j, "betas", p.betas, path.string());
  ReadArray(j, "trans", p.trans, path.string());
  if (j.contains("side")) {
    const auto side =
        j["side"].is_string() ? ParseSide(j["side"].get<std::string>()) : std::nullopt;
    if (!side) throw std::runtime_error(path.string() + ": \"side\" must be \"right\" or \"left\"");
    p.side = *side;
  }
  return p;
}

HandModel LoadModel(const std::string& path) {
  return path.empty() ? HandModel::Default() : HandModel::FromFile(path);
}

Mesh ReadMeshAsIs(const std::filesystem::path& path) {
  MeshReadOptions options;
  options.weld = false;
  return ReadMesh(path, options);
}

SurfaceSamples ReadSamplesCsv(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot open the samples file");
  std::string line;
  int line_number = 1;
  if (!std::getline(in, line) || line.rfind("x,y,z,nx,ny,nz", 0) != 0) {
    throw std::runtime_error(path.string() + ":1: expected the header x,y,z,nx,ny,nz");
  }
  std::vector<std::array<float, 6>> rows;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.empty() || line == "\r") continue;
    std::array<float, 6> r{};
    std::istringstream fields(line);
    std::string cell;
    for (int k = 0; k < 6; ++k) {
      if (!std::getline(fields, cell, ',')) {
        throw std::runtime_error(path.string() + ":" + std::to_string(line_number) +
                                 ": expected 6 comma-separated numbers");
      }
      char* end = nullptr;
      r[k] = std::strtof(cell.c_str(), &end);
      if (end == cell.c_str() || !std::isfinite(r[k])) {
        throw std::runtime_error(path.string() + ":" + std::to_string(line_number) + ": '" + cell +
                                 "' is not a finite number");
      }
    }
    const Vec3f n(r[3], r[4], r[5]);
    if (n.norm() < 1e-12f) {
      throw std::runtime_error(path.string() + ":" + std::to_string(line_number) +
                               ": the normal is zero");
    }
    rows.push_back(r);
  }
  SurfaceSamples s;
  s.points.resize(static_cast<Eigen::Index>(rows.size()), 3);
  s.normals.resize(static_cast<Eigen::Index>(rows.size()), 3);
  s.faces.assign(rows.size(), -1);
  for (size_t i = 0; i < rows.size(); ++i) {
    s.points.row(i) << rows[i][0], rows[i][1], rows[i][2];
    s.normals.row(i) = Vec3f(rows[i][3], rows[i][4], rows[i][5]).normalized().transpose();
  }
  return s;
}

void WriteFieldCsv(const std::filesystem::path& path, const SurfaceSamples& s,
                   const TochField& field) {
  std::unique_ptr<FILE, int (*)(FILE*)> out(std::fopen(path.string().c_str(), "w"), std::fclose);
  if (!out) throw std::runtime_error(path.string() + ": cannot open for writing");
  std::fputs("x,y,z,nx,ny,nz,c,d,yx,yy,yz\n", out.get());
  for (int i = 0; i < s.size(); ++i) {
    std::fprintf(out.get(), "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%d,%.9g,%.9g,%.9g,%.9g\n",
                 s.points(i, 0), s.points(i, 1), s.points(i, 2), s.normals(i, 0), s.normals(i, 1),
                 s.normals(i, 2), field.c[i], field.d(i), field.y(i, 0), field.y(i, 1),
                 field.y(i, 2));
  }
  if (std::ferror(out.get())) throw std::runtime_error(path.string() + ": write failed");
}

void CheckSameTopology(const Mesh& hand, const Mesh& templ, const std::string& what) {
  if (hand.num_vertices() != templ.num_vertices() || hand.num_faces() != templ.num_faces()) {
    throw std::runtime_error(what + " has " + std::to_string(hand.num_vertices()) +
                             " vertices and " + std::to_string(hand.num_faces()) +
                             " faces; the template has " + std::to_string(templ.num_vertices()) +
                             " and " + std::to_string(templ.num_faces()) +
                             ". Export the hand with `toch hand export` to keep its topology");
  }
}

}  // namespace toch::app
