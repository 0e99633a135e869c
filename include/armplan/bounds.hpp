// Bounding volumes: boxes and balls that hold shapes, and lower bounds on two shapes' distance
// from them (include/armplan/sampling.hpp, include/armplan/body_rows.hpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <coal/collision_object.h>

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

// A ball: center and radius.
struct Ball {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0.0;
};

// The ball around points: centered on their bounding box, through the farthest.
inline Ball ball_around(const std::vector<Eigen::Vector3d>& points, double pad = 0.0) {
  if (points.empty()) return Ball{Eigen::Vector3d::Zero(), pad};
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3d& p : points) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  Ball ball{0.5 * (lo + hi), 0.0};
  for (const Eigen::Vector3d& p : points) ball.radius = std::max(ball.radius, (p - ball.center).norm());
  ball.radius += pad;
  return ball;
}

// The local AABB of a shape: its center and half extents in the shape's frame.
inline std::pair<Eigen::Vector3d, Eigen::Vector3d> local_box(coal::CollisionGeometry& shape) {
  shape.computeLocalAABB();
  const coal::AABB& box = shape.aabb_local;
  return {0.5 * (box.min_ + box.max_), 0.5 * (box.max_ - box.min_)};
}

}  // namespace armplan_native
