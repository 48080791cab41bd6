#pragma once

/// A triangle mesh and its file formats.
///
/// A `Mesh` is a plain value: vertex positions and triangles. Readers weld vertices that share a
/// position (OBJ and PLY files often split vertices along UV seams) and drop degenerate faces, so
/// that a closed surface split along seams reads back closed. Welding goes by position only: two
/// vertices that a file keeps apart at one position (a pinch in a scan) become one, which can
/// leave a non-manifold edge. Writers keep the vertex and face order exactly as given.

#include <filesystem>
#include <stdexcept>
#include <string>

#include "toch/core/types.h"

namespace toch {

struct Mesh {
  /// Vertex positions, metres.
  Points3f vertices;
  /// Triangles, counter-clockwise seen from outside.
  Faces faces;

  int num_vertices() const { return static_cast<int>(vertices.rows()); }
  int num_faces() const { return static_cast<int>(faces.rows()); }
};

/// Whether every directed edge `(a, b)` of the triangles appears exactly once and its reverse
/// `(b, a)` exactly once: the surface is closed and consistently oriented, so inside tests and
/// volumes are well defined.
bool IsClosedAndOriented(const Mesh& mesh);

/// The signed volume enclosed by a closed mesh, m³: `Σ_f a·(b × c) / 6`. Positive when the faces
/// are counter-clockwise seen from outside.
double SignedVolume(const Mesh& mesh);

/// An error reading or writing a mesh file. The message names the file and, for a malformed line,
/// its 1-based line number (`path:line: reason`).
class MeshIoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct MeshReadOptions {
  /// Weld and clean after reading (`WeldAndClean`). Off, the vertices and faces are kept exactly
  /// as in the file: for a posed hand, whose vertex order must match its template's.
  bool weld = true;
  /// A vertex whose x, y and z each lie within this (metres) of an earlier kept vertex is merged
  /// into the earliest such vertex. Zero merges only equal positions (`-0` equals `+0`).
  /// Precondition: finite and >= 0.
  double weld_tolerance = 0.0;
  /// Drop faces with a repeated vertex index or a zero area after welding.
  bool drop_degenerate_faces = true;
};

/// Reads a mesh, its format chosen by the file extension (any case):
/// - `.obj`: `v` and `f` records; polygons are fan-triangulated; `v/vt/vn` forms, negative
///   indices and other records are accepted;
/// - `.ply`: ascii, binary little- or big-endian; the `vertex` element's x, y, z and the `face`
///   element's index list;
/// - `.stl`: binary (told apart by its size: 84 + 50 bytes per triangle) or ASCII; each facet's
///   three corners, welded by `weld` (the stored normals are ignored: the winding defines the
///   outside);
/// - `.gltf` (with its buffers) and `.glb`: glTF 2.0 through TinyGLTF; every triangle primitive
///   of the default scene, with its node's transform (gltf_mesh.h).
/// Every index is checked and every position must be a finite float. Units are kept as stored
/// (toch works in metres; `PrepareObjectMesh` warns of millimetres).
/// Throws `MeshIoError` for a missing, unreadable or malformed file, its message
/// `path:line: reason` for a text line or header line, and `path: element 'face' index i of n:
/// reason` for binary PLY data; `std::invalid_argument` for invalid `options`.
Mesh ReadMesh(const std::filesystem::path& path, const MeshReadOptions& options = {});

/// Writes an OBJ or a PLY chosen by extension (`.obj`, `.ply`; the other formats are read only),
/// keeping the vertex and face order. OBJ coordinates are written in their shortest form that
/// reads back to the same float; PLY is written as binary little-endian with float x, y, z and
/// `list uchar int vertex_indices`. Throws `MeshIoError` for an unsupported extension or a failed
/// write, and `std::invalid_argument` for a mesh with a non-finite vertex or a face index out of
/// range.
void WriteMesh(const std::filesystem::path& path, const Mesh& mesh);

/// Merges vertices with equal positions (within `tolerance`, as `MeshReadOptions::weld_tolerance`)
/// and drops degenerate faces (a repeated index or an exactly zero area), in place. Keeps the first
/// occurrence of each vertex, so the order of the survivors is preserved; faces keep their order
/// and their winding. Unreferenced vertices are kept.
/// Throws `std::invalid_argument` for a negative or non-finite `tolerance`, a non-finite vertex or
/// a face index out of range.
void WeldAndClean(Mesh& mesh, double tolerance = 0.0, bool drop_degenerate_faces = true);

}  // namespace toch
