#pragma once

/// Force closure of a grasp from its contact points and normals.
///
/// A grasp is in force closure when its contacts can resist any external wrench (force and
/// torque) on the object. Each contact is a soft finger with Coulomb friction: the hand pushes
/// along the inward normal `-n`; the tangential force is at most `friction` times the normal
/// force (the cone is linearised by `cone_edges` edges), and the torque about the normal at most
/// `friction · torsion_radius_m` times it (a fingertip pad's patch, as in the soft-finger model
/// of Mason and Salisbury; without it two opposed contacts could not resist a torque about the
/// line joining them).
///
/// The primitive wrenches of a contact at `p` with unit normal force along `-n` are, for every
/// cone edge `f_j` and sign `s = ±1`,
///
///   w = [ f_j ; ((p - c) × f_j + s · friction · torsion_radius_m · (-n)) / torque_scale_m ]
///
/// (`c` the reference point, torques divided by a length so that forces and torques weigh
/// alike). The grasp wrench space is their convex hull (the sum of the normal forces is one). The
/// grasp is in force closure when that hull contains the origin in its interior; the test
/// requires a margin: the cross-polytope with vertices `±margin · e_k` (k = 1..6) must lie in the
/// hull, which a full-dimensional hull around the origin passes for a small enough margin and a
/// flat or one-sided one never does. Each vertex is tested by non-negative least squares
/// (Lawson and Hanson) on the convex combination.
///
/// Units: metres; normals are unit vectors in the same frame as the points.

#include <vector>

#include "toch/core/status.h"
#include "toch/core/types.h"

namespace toch::replay {

/// A contact between the hand and the object.
struct GraspContact {
  /// On the object's surface, metres.
  Vec3d point = Vec3d::Zero();
  /// The object's outward unit surface normal there; the hand pushes along `-normal`.
  Vec3d normal = Vec3d::UnitZ();
};

struct ForceClosureOptions {
  /// Coulomb friction coefficient.
  double friction = 0.5;
  /// Edges of the linearised friction cone (>= 3).
  int cone_edges = 8;
  /// Radius of a contact's patch for its torsional friction, metres (0: hard point contacts).
  double torsion_radius_m = 0.005;
  /// The cross-polytope's half-diagonal in the wrench space (forces of a unit total normal
  /// force; torques divided by `torque_scale_m`), > 0.
  double margin = 1e-3;

  /// Ok, or `ForceClosureOptions::x = v. Violated constraint: ...`.
  Status Validate() const;
};

/// Whether `contacts` hold the object in force closure; `reference` is the torques' origin (the
/// object's centre) and `torque_scale_m` (> 0) the length that torques are divided by (the
/// object's radius). Fewer than two contacts are never in closure. Throws
/// `std::invalid_argument` for invalid options or a non-positive `torque_scale_m`.
bool IsForceClosure(const std::vector<GraspContact>& contacts, const Vec3d& reference,
                    double torque_scale_m, const ForceClosureOptions& options = {});

}  // namespace toch::replay
