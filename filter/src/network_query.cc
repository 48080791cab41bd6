#include "network_query.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <unordered_map>

namespace toch::filter::internal {
namespace {

struct CellHash {
  size_t operator()(const Eigen::Vector3i& c) const {
    return (static_cast<size_t>(c.x()) * 73856093u) ^ (static_cast<size_t>(c.y()) * 19349663u) ^
           (static_cast<size_t>(c.z()) * 83492791u);
  }
};

}  // namespace

QueryRegion::QueryRegion(const Points3f& points, double radius)
    : num_points_(static_cast<int>(points.rows())), everything_(radius <= 0.0) {
  if (everything_) return;
  const float cell = static_cast<float>(radius);
  const float r2 = cell * cell;
  const auto cell_of = [cell](const Eigen::RowVector3f& p) {
    return Eigen::Vector3i(static_cast<int>(std::floor(p.x() / cell)),
                           static_cast<int>(std::floor(p.y() / cell)),
                           static_cast<int>(std::floor(p.z() / cell)));
  };
  std::unordered_map<Eigen::Vector3i, std::vector<int>, CellHash> grid;
  for (int i = 0; i < num_points_; ++i) grid[cell_of(points.row(i))].push_back(i);
  offsets_.assign(1, 0);
  offsets_.reserve(num_points_ + 1);
  for (int i = 0; i < num_points_; ++i) {
    const Eigen::Vector3i c = cell_of(points.row(i));
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(c + Eigen::Vector3i(dx, dy, dz));
          if (it == grid.end()) continue;
          for (int j : it->second) {
            if ((points.row(j) - points.row(i)).squaredNorm() <= r2) neighbours_.push_back(j);
          }
        }
      }
    }
    offsets_.push_back(static_cast<int>(neighbours_.size()));
  }
}

std::vector<uint8_t> QueryRegion::Mask(const std::vector<uint8_t>& c) const {
  if (everything_) return std::vector<uint8_t>(num_points_, 1);
  std::vector<uint8_t> mask(num_points_, 0);
  for (int i = 0; i < num_points_; ++i) {
    if (!c[i]) continue;
    for (int k = offsets_[i]; k < offsets_[i + 1]; ++k) mask[neighbours_[k]] = 1;
  }
  return mask;
}

std::vector<int> QueryRegion::Select(const std::vector<uint8_t>& c) const {
  const std::vector<uint8_t> mask = Mask(c);
  std::vector<int> selected;
  for (int i = 0; i < num_points_; ++i) {
    if (mask[i]) selected.push_back(i);
  }
  return selected;
}

std::vector<int> ChooseEncoderPoints(int num_points, int count, uint64_t seed) {
  std::vector<int> all(num_points);
  std::iota(all.begin(), all.end(), 0);
  if (count >= num_points) return all;
  std::mt19937_64 rng(seed);
  for (int i = 0; i < count; ++i) {
    std::uniform_int_distribution<int> pick(i, num_points - 1);
    std::swap(all[i], all[pick(rng)]);
  }
  all.resize(count);
  std::sort(all.begin(), all.end());
  return all;
}

std::vector<int> CapQueries(const std::vector<int>& selected, int cap) {
  const int n = static_cast<int>(selected.size());
  if (cap <= 0 || cap >= n) return selected;
  std::vector<int> kept(cap);
  for (int i = 0; i < cap; ++i) kept[i] = selected[static_cast<int64_t>(i) * n / cap];
  return kept;
}

}  // namespace toch::filter::internal
