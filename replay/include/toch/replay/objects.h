#pragma once

/// Procedural graspable objects and their split by family.
///
/// Every family yields a closed, consistently outward-oriented (counter-clockwise from outside)
/// triangle mesh of 2k–20k triangles (any count from 10^3 to 10^6 with
/// `MakeObjectWithFaces`), centred on its bounding box, its largest extent within the
/// graspable range of about 3–25 cm. Dimensions are drawn from the seed. Surfaces of revolution
/// have their axis along z. The mug is a union of two closed parts (a thick-walled cup and a
/// handle whose ends are buried in the cup's wall); every other family is one closed surface.
///
/// Every family is symmetric under the mirror `x -> -x` of its own frame, so that a left hand can
/// grasp the mirror image of the object that a right hand grasps (see synth.h).

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "toch/core/mesh.h"

namespace toch::replay {

enum class ObjectFamily {
  kSphere,
  kEllipsoid,
  kRoundedBox,
  kCylinder,
  kCapsule,
  kCone,
  kTorus,
  kMug,
  kBottle,
  kBowl,
};
inline constexpr int kNumObjectFamilies = 10;

/// Every family, in declaration order.
const std::array<ObjectFamily, kNumObjectFamilies>& AllObjectFamilies();

/// The snake_case name: "sphere", "ellipsoid", "rounded_box", "cylinder", "capsule", "cone",
/// "torus", "mug", "bottle", "bowl".
std::string_view ObjectFamilyName(ObjectFamily family);
/// Parses a name above; anything else is `std::nullopt`.
std::optional<ObjectFamily> ParseObjectFamily(std::string_view name);

/// The default split by family: test families are never seen in training.
///   train: sphere, ellipsoid, rounded_box, cylinder, capsule, cone, torus
///   val:   bowl
///   test:  mug, bottle
/// The test families are the two composite shapes (a handle, a neck and shoulder) that no
/// training family resembles; the validation family is the one concave shape.
std::vector<ObjectFamily> DefaultFamilies(std::string_view split);

/// The graspable range of an object's largest bounding-box extent, metres.
inline constexpr double kMinObjectExtentM = 0.03;
inline constexpr double kMaxObjectExtentM = 0.25;
/// The range of triangle counts of a procedural object (`MakeObject`).
inline constexpr int kMinObjectFaces = 2000;
inline constexpr int kMaxObjectFaces = 20000;

/// An object mesh with its identity.
struct SynthObject {
  /// Unique id within a dataset, e.g. "mug_003" or the stem of a user mesh's file.
  std::string id;
  /// The family's name, or "mesh" for a user mesh.
  std::string family;
  /// The mesh in the object's own frame (`p_obj`), metres.
  Mesh mesh;
};

/// A procedural object of `family` with dimensions drawn from `seed` (the same seed gives the
/// same bytes on every platform). Its id is `<family>_<seed>`.
SynthObject MakeObject(ObjectFamily family, std::uint64_t seed);

/// The range of `target_faces` of `MakeObjectWithFaces`.
inline constexpr int kMinTessellatedFaces = 1000;
inline constexpr int kMaxTessellatedFaces = 1'000'000;

/// `MakeObject(family, seed)` tessellated more finely or more coarsely: the same dimensions and
/// the same surface (each profile, revolution and grid sampled with every step count scaled
/// alike), with a face count within 5% of `target_faces`, closed and outward-oriented as above.
/// For benchmarks of how a stage's cost grows with the object's triangles. Its id is
/// `<family>_<seed>_<faces>f`. Throws `std::invalid_argument` for `target_faces` outside
/// [`kMinTessellatedFaces`, `kMaxTessellatedFaces`].
SynthObject MakeObjectWithFaces(ObjectFamily family, std::uint64_t seed, int target_faces);

}  // namespace toch::replay
