#pragma once

/// File formats and shared steps of the `toch` subcommands.

#include <filesystem>
#include <optional>
#include <string>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/core/sampling.h"

namespace toch::app {

/// Reads `{"pose":[48], "betas":[10], "trans":[3], "side":"right"}`. Missing keys take zeros and
/// the right side. Throws `std::runtime_error` naming the file and the key.
HandParams ReadParamsJson(const std::filesystem::path& path);

/// The model at `path`, or the embedded default when `path` is empty.
HandModel LoadModel(const std::string& path);

/// Reads a mesh that must keep its vertex order exactly (a posed hand): no welding.
Mesh ReadMeshAsIs(const std::filesystem::path& path);

/// Reads object samples from a CSV with the header `x,y,z,nx,ny,nz`; normals are normalised.
/// Throws `std::runtime_error` naming the file and the line.
SurfaceSamples ReadSamplesCsv(const std::filesystem::path& path);

/// Writes `x,y,z,nx,ny,nz,c,d,yx,yy,yz`, one row per object point.
void WriteFieldCsv(const std::filesystem::path& path, const SurfaceSamples& samples,
                   const TochField& field);

/// Why the weights file `weights`, named by the config key `key`, cannot be used, with the fix;
/// `std::nullopt` when it is a regular file. Relative paths are read from the current folder.
std::optional<std::string> MissingWeightsReason(const std::filesystem::path& weights,
                                                const std::string& key);

/// Throws `std::runtime_error`, prefixed by `config`, when `MissingWeightsReason` gives a reason.
void RequireWeights(const std::filesystem::path& weights, const std::string& config,
                    const std::string& key);

/// Throws `std::runtime_error` unless `hand` has the template's vertex and face counts.
void CheckSameTopology(const Mesh& hand, const Mesh& templ, const std::string& what);

}  // namespace toch::app
