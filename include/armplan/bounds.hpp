// Bounding volumes' distances: lower bounds on two shapes' distance from boxes that hold them
// (include/armplan/sampling.hpp, include/armplan/body_rows.hpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>

namespace armplan_native {

// An oriented box in the world: its center, its axes (the columns of rot) and half extents.
struct OrientedBox {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Matrix3d rot = Eigen::Matrix3d::Identity();
  Eigen::Vector3d half = Eigen::Vector3d::Zero();
};

// A lower bound on the distance between two oriented boxes when positive: the largest gap
// between their projections on the 15 axes of the separating axis theorem (<= 0 when no axis
// separates them).
inline double box_gap(const OrientedBox& a, const OrientedBox& b) {
  const Eigen::Matrix3d r = a.rot.transpose() * b.rot;  // b's axes in a's frame (columns)
  const Eigen::Vector3d t = a.rot.transpose() * (b.center - a.center);
  const Eigen::Matrix3d ar = r.cwiseAbs();
  double gap = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i)
    gap = std::max(gap, std::abs(t[i]) - a.half[i] - ar.row(i).dot(b.half));
  for (int j = 0; j < 3; ++j)
    gap = std::max(gap, std::abs(t.dot(r.col(j))) - ar.col(j).dot(a.half) - b.half[j]);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const Eigen::Vector3d axis = Eigen::Vector3d::Unit(i).cross(r.col(j));
      const double norm = axis.norm();
      if (norm < 1e-9) continue;  // parallel edges: the face axes cover them
      const double ra = a.half.dot(axis.cwiseAbs());
      const double rb = b.half.dot((r.transpose() * axis).cwiseAbs());
      gap = std::max(gap, (std::abs(t.dot(axis)) - ra - rb) / norm);
    }
  }
  return gap;
}

// Distance from a point to an axis-aligned box (0 inside).
inline double point_box_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& lo,
                                 const Eigen::Vector3d& hi) {
  const Eigen::Vector3d out = (lo - p).cwiseMax(p - hi).cwiseMax(0.0);
  return out.norm();
}

}  // namespace armplan_native
