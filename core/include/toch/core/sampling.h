#pragma once

/// Seeded, area-uniform samples of a mesh surface.

#include <cstdint>
#include <vector>

#include "toch/core/mesh.h"

namespace toch {

/// Points on a surface with the unit normals of the faces they were drawn from.
struct SurfaceSamples {
  /// `N x 3` positions, metres.
  Points3f points;
  /// `N x 3` unit face normals, pointing out of counter-clockwise faces.
  Points3f normals;
  /// The face each point was drawn from.
  std::vector<int> faces;

  int size() const { return static_cast<int>(points.rows()); }
};

/// Draws `num_points` points uniformly by area. The same mesh, count and seed give the same points
/// on every platform (the generator is `std::mt19937_64`, with its own conversion to floats).
/// The samples do not depend on the winding: the mirror image of a mesh (`x → −x`, winding
/// reversed) gets the mirrored points and normals. Precondition: the mesh has a face of non-zero
/// area.
SurfaceSamples SampleSurface(const Mesh& mesh, int num_points, uint64_t seed);

}  // namespace toch
