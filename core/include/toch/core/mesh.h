#pragma once

/// A triangle mesh and its file formats.
///
/// A `Mesh` is a plain value: vertex positions and triangles. Readers weld vertices that share a
/// position (OBJ and PLY files often split vertices along UV seams) and drop degenerate faces, so
/// that a closed surface reads back as a closed, manifold mesh. Writers keep the vertex and face
/// order exactly as given.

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
  /// Vertices closer than this (metres, per coordinate after quantisation) are merged into one.
  /// Zero merges only bit-identical positions.
  double weld_tolerance = 0.0;
  /// Drop faces with a repeated vertex index or a zero area after welding.
  bool drop_degenerate_faces = true;
};

/// Reads an OBJ (`v` and `f` records; polygons are fan-triangulated; `v/vt/vn` forms, negative
/// indices and other records are accepted) or a PLY (ascii, binary little- or big-endian; the
/// `vertex` element's x, y, z and the `face` element's index list), chosen by the file extension.
/// Throws `MeshIoError`.
Mesh ReadMesh(const std::filesystem::path& path, const MeshReadOptions& options = {});

/// Writes an OBJ or a PLY chosen by extension (`.obj`, `.ply`), keeping the vertex and
/// face order. PLY is written as binary little-endian. Throws `MeshIoError`.
void WriteMesh(const std::filesystem::path& path, const Mesh& mesh);

/// Merges vertices with equal positions (within `tolerance`) and drops degenerate faces, in place.
/// Keeps the first occurrence of each vertex, so the order of the survivors is preserved.
void WeldAndClean(Mesh& mesh, double tolerance = 0.0, bool drop_degenerate_faces = true);

}  // namespace toch
