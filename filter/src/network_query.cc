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
  const auto cell_of = [cell](const Eigen::Vector3f& p) {
    return Eigen::Vector3i(static_cast<int>(std::floor(p.x() / cell)),
                           static_cast<int>(std::floor(p.y() / cell)),
                           static_cast<int>(std::floor(p.z() / cell)));
  };
  // The points sorted by cell, contiguous, and each cell's range of them: the distance tests of
  // the 27 cells around a point then run over packed coordinates.
  std::vector<Eigen::Vector3i> cells(num_points_);
  for (int i = 0; i < num_points_; ++i) cells[i] = cell_of(points.row(i).transpose());
  std::vector<int> order(num_points_);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&cells](int a, int b) {
    return std::lexicographical_compare(cells[a].data(), cells[a].data() + 3, cells[b].data(),
                                        cells[b].data() + 3);
  });
  std::vector<Eigen::Vector3f> sorted(num_points_);
  std::unordered_map<Eigen::Vector3i, std::pair<int, int>, CellHash> ranges;
  for (int k = 0; k < num_points_; ++k) {
    sorted[k] = points.row(order[k]).transpose();
    auto [it, inserted] = ranges.try_emplace(cells[order[k]], k, k + 1);
    if (!inserted) it->second.second = k + 1;
  }
  // At most the points of the 27 cells around each point: reserved (not touched) up front, so
  // that the lists never move.
  std::size_t bound = 0;
  for (int i = 0; i < num_points_; ++i) {
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = ranges.find(cells[i] + Eigen::Vector3i(dx, dy, dz));
          if (it != ranges.end()) bound += it->second.second - it->second.first;
        }
      }
    }
  }
  neighbours_.reserve(bound);
  offsets_.assign(1, 0);
  offsets_.reserve(num_points_ + 1);
  for (int i = 0; i < num_points_; ++i) {
    const Eigen::Vector3f p = points.row(i).transpose();
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = ranges.find(cells[i] + Eigen::Vector3i(dx, dy, dz));
          if (it == ranges.end()) continue;
          for (int k = it->second.first; k < it->second.second; ++k) {
            if ((sorted[k] - p).squaredNorm() <= r2) neighbours_.push_back(order[k]);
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
