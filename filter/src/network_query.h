#pragma once

/// Internal: the points a decoder queries, and the choice of the encoder's points. Shared by the
/// dataset (training) and the denoisers (inference), so that both draw them the same way.

#include <cstdint>
#include <vector>

#include "toch/core/types.h"

namespace toch::filter::internal {

/// The points of an object within a radius of a set of its points (a dilation over the object's
/// samples). The neighbour lists are built once per object, with a hashed grid.
class QueryRegion {
 public:
  /// `radius` in metres; zero makes every point part of every region.
  QueryRegion(const Points3f& points, double radius);

  /// The points within the radius of a point with `c = 1`, increasing. Precondition: `c` has the
  /// object's point count.
  std::vector<int> Select(const std::vector<uint8_t>& c) const;
  /// The same as a mask of the object's point count.
  std::vector<uint8_t> Mask(const std::vector<uint8_t>& c) const;

  int size() const { return num_points_; }

 private:
  int num_points_;
  bool everything_;
  /// The neighbours of point `i` (itself included) are `neighbours_[offsets_[i] .. offsets_[i+1])`.
  std::vector<int> offsets_;
  std::vector<int> neighbours_;
};

/// The encoder's `count` points among `num_points` (all when fewer), increasing: a seeded random
/// subset.
std::vector<int> ChooseEncoderPoints(int num_points, int count, uint64_t seed);

/// At most `cap` of `selected` (all when `cap` is 0 or not smaller), evenly spaced in its order.
std::vector<int> CapQueries(const std::vector<int>& selected, int cap);

}  // namespace toch::filter::internal
