#pragma once

/// The glTF 2.0 reader behind `ReadMesh` (`.gltf` with its buffers, `.glb`), through TinyGLTF.

#include <filesystem>

#include "toch/core/mesh.h"

namespace toch::internal {

/// Every triangle primitive (modes triangles, strip and fan) of every mesh that the default scene
/// (or the first scene; without scenes, every mesh as it is) instantiates, with its node's world
/// transform applied (a mirroring transform reverses the winding). glTF's unit is the metre.
/// Images are not decoded. Throws `MeshIoError` (`path: reason`).
Mesh ReadGltf(const std::filesystem::path& path);

}  // namespace toch::internal
