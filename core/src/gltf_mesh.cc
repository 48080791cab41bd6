#include "gltf_mesh.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace toch::internal {
namespace {

namespace fs = std::filesystem;

/// Nodes nest at most this deep; deeper (or cyclic) hierarchies are rejected.
constexpr int kMaxNodeDepth = 64;

[[noreturn]] void Fail(const fs::path& path, const std::string& reason) {
  throw MeshIoError(path.string() + ": " + reason);
}

/// Leaves images undecoded: only the geometry is read.
bool SkipImage(tinygltf::Image*, const int, std::string*, std::string*, int, int,
               const unsigned char*, int, void*) {
  return true;
}

/// A node's local transform: its `matrix` (column-major) or `T · R · S`.
Eigen::Matrix4d LocalTransform(const tinygltf::Node& node) {
  Eigen::Matrix4d local = Eigen::Matrix4d::Identity();
  if (node.matrix.size() == 16) {
    for (int i = 0; i < 16; ++i) local(i % 4, i / 4) = node.matrix[static_cast<size_t>(i)];
    return local;
  }
  Eigen::Affine3d t = Eigen::Affine3d::Identity();
  if (node.translation.size() == 3) {
    t.translate(Eigen::Vector3d(node.translation[0], node.translation[1], node.translation[2]));
  }
  if (node.rotation.size() == 4) {  // glTF stores x, y, z, w.
    t.rotate(
        Eigen::Quaterniond(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2])
            .normalized());
  }
  if (node.scale.size() == 3) t.scale(Eigen::Vector3d(node.scale[0], node.scale[1], node.scale[2]));
  return t.matrix();
}

class GltfReader {
 public:
  GltfReader(const fs::path& path, const tinygltf::Model& model) : path_(path), model_(model) {}

  Mesh Read() {
    if (model_.scenes.empty()) {
      for (size_t m = 0; m < model_.meshes.size(); ++m) {
        AppendMesh(static_cast<int>(m), Eigen::Matrix4d::Identity());
      }
    } else {
      const int scene = model_.defaultScene >= 0 ? model_.defaultScene : 0;
      if (scene >= static_cast<int>(model_.scenes.size())) {
        Fail(path_, "no scene " + std::to_string(scene));
      }
      for (int node : model_.scenes[static_cast<size_t>(scene)].nodes) {
        Visit(node, Eigen::Matrix4d::Identity(), 0);
      }
    }
    if (triangles_.empty()) Fail(path_, "no triangles in the file's meshes");
    Mesh mesh;
    mesh.vertices = Eigen::Map<const Points3f>(positions_.data(),
                                               static_cast<Eigen::Index>(positions_.size() / 3), 3);
    mesh.faces = Eigen::Map<const Faces>(triangles_.data(),
                                         static_cast<Eigen::Index>(triangles_.size() / 3), 3);
    return mesh;
  }

 private:
  void Visit(int index, const Eigen::Matrix4d& parent, int depth) {
    if (index < 0 || index >= static_cast<int>(model_.nodes.size())) {
      Fail(path_, "a scene refers to node " + std::to_string(index) + ", which does not exist");
    }
    if (depth > kMaxNodeDepth) {
      Fail(path_, "nodes nest deeper than " + std::to_string(kMaxNodeDepth) + " (a cycle?)");
    }
    const tinygltf::Node& node = model_.nodes[static_cast<size_t>(index)];
    const Eigen::Matrix4d world = parent * LocalTransform(node);
    if (node.mesh >= 0) AppendMesh(node.mesh, world);
    for (int child : node.children) Visit(child, world, depth + 1);
  }

  /// The element data of `accessor`: its first byte and stride, checked against its buffer.
  const unsigned char* Data(const tinygltf::Accessor& accessor, size_t element_size, size_t* stride,
                            const std::string& what) const {
    if (accessor.sparse.isSparse) Fail(path_, what + ": sparse accessors are not supported");
    if (accessor.bufferView < 0 ||
        accessor.bufferView >= static_cast<int>(model_.bufferViews.size())) {
      Fail(path_, what + ": the accessor has no buffer view");
    }
    const tinygltf::BufferView& view = model_.bufferViews[static_cast<size_t>(accessor.bufferView)];
    if (view.buffer < 0 || view.buffer >= static_cast<int>(model_.buffers.size())) {
      Fail(path_, what + ": the buffer view refers to a missing buffer");
    }
    const std::vector<unsigned char>& buffer =
        model_.buffers[static_cast<size_t>(view.buffer)].data;
    *stride = view.byteStride > 0 ? view.byteStride : element_size;
    const size_t begin = view.byteOffset + accessor.byteOffset;
    const size_t span = accessor.count == 0 ? 0 : (accessor.count - 1) * *stride + element_size;
    const size_t view_end = view.byteOffset + view.byteLength;
    if (view_end > buffer.size() || begin > view_end || span > view_end - begin) {
      Fail(path_, what + ": the accessor reaches past the end of its buffer");
    }
    return buffer.data() + begin;
  }

  void AppendMesh(int index, const Eigen::Matrix4d& transform) {
    if (index < 0 || index >= static_cast<int>(model_.meshes.size())) {
      Fail(path_, "a node refers to mesh " + std::to_string(index) + ", which does not exist");
    }
    const tinygltf::Mesh& mesh = model_.meshes[static_cast<size_t>(index)];
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
      AppendPrimitive(mesh.primitives[p], transform,
                      "mesh " + std::to_string(index) + " primitive " + std::to_string(p));
    }
  }

  void AppendPrimitive(const tinygltf::Primitive& primitive, const Eigen::Matrix4d& transform,
                       const std::string& what) {
    const int mode = primitive.mode < 0 ? TINYGLTF_MODE_TRIANGLES : primitive.mode;
    if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
        mode != TINYGLTF_MODE_TRIANGLE_FAN) {
      return;  // Points and lines have no surface.
    }
    const auto position = primitive.attributes.find("POSITION");
    if (position == primitive.attributes.end()) Fail(path_, what + ": no POSITION attribute");
    if (position->second < 0 || position->second >= static_cast<int>(model_.accessors.size())) {
      Fail(path_, what + ": the POSITION accessor does not exist");
    }
    const tinygltf::Accessor& positions = model_.accessors[static_cast<size_t>(position->second)];
    if (positions.type != TINYGLTF_TYPE_VEC3 ||
        positions.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT) {
      Fail(path_, what + ": POSITION must be float VEC3 (quantized positions are not supported)");
    }
    const int64_t base = static_cast<int64_t>(positions_.size() / 3);
    if (base + static_cast<int64_t>(positions.count) > std::numeric_limits<int>::max()) {
      Fail(path_, "too many vertices");
    }
    size_t stride = 0;
    const unsigned char* data = Data(positions, 3 * sizeof(float), &stride, what + " POSITION");
    for (size_t i = 0; i < positions.count; ++i) {
      float xyz[3];
      std::memcpy(xyz, data + i * stride, sizeof(xyz));
      const Eigen::Vector4d p = transform * Eigen::Vector4d(xyz[0], xyz[1], xyz[2], 1.0);
      for (int axis = 0; axis < 3; ++axis) {
        const auto value = static_cast<float>(p(axis));
        if (!std::isfinite(value)) Fail(path_, what + ": a vertex position is not a finite float");
        positions_.push_back(value);
      }
    }

    std::vector<int64_t> indices;
    if (primitive.indices >= 0) {
      if (primitive.indices >= static_cast<int>(model_.accessors.size())) {
        Fail(path_, what + ": the index accessor does not exist");
      }
      const tinygltf::Accessor& accessor = model_.accessors[static_cast<size_t>(primitive.indices)];
      const int size = accessor.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE    ? 1
                       : accessor.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ? 2
                       : accessor.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT   ? 4
                                                                                          : 0;
      if (accessor.type != TINYGLTF_TYPE_SCALAR || size == 0) {
        Fail(path_, what + ": indices must be unsigned byte, short or int scalars");
      }
      size_t index_stride = 0;
      const unsigned char* index_data =
          Data(accessor, static_cast<size_t>(size), &index_stride, what + " indices");
      for (size_t i = 0; i < accessor.count; ++i) {
        uint32_t value = 0;
        std::memcpy(&value, index_data + i * index_stride, static_cast<size_t>(size));
        if (value >= positions.count) {
          Fail(path_, what + ": index " + std::to_string(value) + " out of range (" +
                          std::to_string(positions.count) + " vertices)");
        }
        indices.push_back(value);
      }
    } else {
      for (size_t i = 0; i < positions.count; ++i) indices.push_back(static_cast<int64_t>(i));
    }

    // A mirroring transform turns counter-clockwise triangles clockwise.
    const bool mirrored = transform.topLeftCorner<3, 3>().determinant() < 0.0;
    const auto add = [&](int64_t a, int64_t b, int64_t c) {
      if (mirrored) std::swap(b, c);
      for (int64_t v : {a, b, c}) triangles_.push_back(static_cast<int>(base + v));
    };
    const size_t n = indices.size();
    if (mode == TINYGLTF_MODE_TRIANGLES) {
      if (n % 3 != 0) {
        Fail(path_, what + ": " + std::to_string(n) + " indices, not a multiple of 3");
      }
      for (size_t i = 0; i + 2 < n; i += 3) add(indices[i], indices[i + 1], indices[i + 2]);
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
      for (size_t i = 0; i + 2 < n; ++i) {
        if (i % 2 == 0) {
          add(indices[i], indices[i + 1], indices[i + 2]);
        } else {
          add(indices[i + 1], indices[i], indices[i + 2]);
        }
      }
    } else {
      for (size_t i = 1; i + 1 < n; ++i) add(indices[0], indices[i], indices[i + 1]);
    }
  }

  const fs::path& path_;
  const tinygltf::Model& model_;
  std::vector<float> positions_;
  std::vector<int> triangles_;
};

}  // namespace

Mesh ReadGltf(const fs::path& path) {
  std::string extension = path.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (!fs::is_regular_file(path)) Fail(path, "cannot open: no such file");
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(SkipImage, nullptr);
  tinygltf::Model model;
  std::string error, warning;
  const bool ok = extension == ".glb"
                      ? loader.LoadBinaryFromFile(&model, &error, &warning, path.string())
                      : loader.LoadASCIIFromFile(&model, &error, &warning, path.string());
  if (!ok) {
    while (!error.empty() && std::isspace(static_cast<unsigned char>(error.back())))
      error.pop_back();
    Fail(path,
         "not a readable glTF file: " + (error.empty() ? std::string("unknown error") : error));
  }
  return GltfReader(path, model).Read();
}

}  // namespace toch::internal
