#pragma once

/// Preparing a scanned object mesh for TOCH: repair at registration, and the winding-number check
/// that the result encloses a volume.
///
/// Scans come with a few defects: faces wound the wrong way, small holes, duplicated triangles and
/// zero-volume pairs (the same three vertices wound both ways), edges shared by more than two
/// faces. TOCH reads the object through its samples' normals (the field's rays leave along them,
/// and its concavity check casts against the object) and through inside tests (the fit's
/// penetration term, the intersection metrics: `RayScene::Contains`, whose first-hit rule is exact
/// on a closed, outward-facing surface). So every mesh that is registered as an object goes
/// through `PrepareObjectMesh` once:
///
///  1. duplicated triangles are merged and zero-volume pairs removed;
///  2. the faces are oriented consistently across every edge that two faces share, and each
///     connected part faces outwards (positive signed volume);
///  3. each hole whose rim is a simple loop of at most `max_hole_edges` edges is closed with a fan
///     around the rim's centroid;
///  4. the result must enclose a volume: points just inside its surface must have a generalised
///     winding number (Jacobson et al. 2013) above 1/2. A sheet or an open shell fails, with the
///     reason; defects that are left (a non-manifold edge, a large hole) are reported and kept.
///
/// Every step keeps the vertices and the order of the surviving faces; a closed, outward-oriented
/// mesh comes back unchanged. Units are metres; a mesh more than `millimetre_extent_m` across is
/// reported as probably in millimetres (a warning: it is still accepted).
///
/// The winding number is exact on any mesh and tolerates every defect above, but it visits every
/// triangle: 0.3 ms of CPU a query on the 16k-triangle YCB sugar box, against 0.5 µs for the three
/// rays of `RayScene::Contains` (bench/field_benchmark.cc, `BM_Inside*`), 600 times more. It is
/// therefore the registration's check (about 40 ms a scan, `BM_PrepareObjectMesh`), not the hot
/// path's inside test: the repair makes the mesh closed, where the rays are exact. The TOCH field
/// itself asks only whether points are inside the hand, whose model is closed by construction.

#include <cstdint>
#include <string>

#include "toch/core/mesh.h"

namespace toch {

/// The generalised winding number of `mesh` at `point`: the signed solid angle of its triangles
/// seen from the point, over 4π (Van Oosterom and Strackee's formula). 1 inside and 0 outside a
/// closed, outward-oriented surface; it degrades gracefully across holes and flipped faces.
double WindingNumber(const Mesh& mesh, const Vec3d& point);

struct MeshRepairOptions {
  /// A hole whose rim has at most this many edges is closed (0: none is). Precondition: >= 0.
  int max_hole_edges = 64;
  /// Points probed just inside the surface for the winding-number check. Precondition: > 0.
  int num_volume_probes = 64;
  /// The probes' distance below the surface, as a fraction of the bounding box's diagonal.
  double probe_depth_fraction = 1e-3;
  /// The mesh encloses a volume when at least this fraction of the probes has a winding number
  /// above 1/2. Precondition: in (0, 1].
  double min_enclosed_fraction = 0.9;
  /// A mesh larger than this across (metres) is reported as probably in millimetres.
  double millimetre_extent_m = 2.0;
  std::uint64_t probe_seed = 1;
};

/// What `RepairMesh` changed, and what it left.
struct MeshRepairReport {
  /// Triangles removed: copies of another one, or zero-volume pairs.
  int duplicate_faces_removed = 0;
  /// Triangles whose winding was reversed.
  int faces_flipped = 0;
  /// Holes closed, and the triangles added to close them.
  int holes_filled = 0;
  int faces_added = 0;
  /// Left after the repair: edges of one face (on the rims of holes not closed) and edges of
  /// more than two faces.
  int boundary_edges = 0;
  int non_manifold_edges = 0;
  /// Whether the result is closed and consistently oriented (`IsClosedAndOriented`).
  bool closed_and_oriented = false;

  bool changed() const { return duplicate_faces_removed + faces_flipped + faces_added > 0; }
  /// One line for the log, e.g. "reversed 120 faces, closed 2 holes with 31 faces; left: 1
  /// non-manifold edge", or "closed and consistently oriented".
  std::string Summary() const;
};

/// Steps 1 to 3 above, in place. Throws `std::invalid_argument` for invalid options, a face index
/// out of range or a non-finite vertex.
MeshRepairReport RepairMesh(Mesh& mesh, const MeshRepairOptions& options = {});

/// All four steps, for the object mesh named `name` (as in "object 'mug'" or a file path): repairs
/// `mesh` in place, logs what changed and warns of millimetres. Throws `std::invalid_argument`,
/// with a message that names `name`, what is wrong and what to do, for a mesh with no area or one
/// that encloses no volume.
MeshRepairReport PrepareObjectMesh(Mesh& mesh, const std::string& name,
                                   const MeshRepairOptions& options = {});

/// `ReadMesh(path)` then `PrepareObjectMesh` under the file's name: how every command reads an
/// object. Throws `MeshIoError` or `std::invalid_argument`, as those do.
Mesh ReadObjectMesh(const std::filesystem::path& path);

}  // namespace toch
