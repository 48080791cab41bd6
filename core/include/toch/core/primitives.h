#pragma once

/// Procedural, closed, outward-oriented triangle meshes, for tests, benchmarks and the demo.

#include "toch/core/mesh.h"

namespace toch {

/// A sphere of `radius` centred at the origin, `rings` latitude bands (>= 2) and `segments`
/// longitude sectors (>= 3): `2·segments·(rings − 1)` triangles.
Mesh MakeSphere(float radius, int rings, int segments);

/// An axis-aligned box centred at the origin with the given half extents: 12 triangles.
Mesh MakeBox(const Vec3f& half_extents);

/// A torus about the z axis: tube centre circle of radius `major_radius`, tube radius
/// `minor_radius`, `major_segments x minor_segments` quads: `2·major·minor` triangles.
Mesh MakeTorus(float major_radius, float minor_radius, int major_segments, int minor_segments);

}  // namespace toch
