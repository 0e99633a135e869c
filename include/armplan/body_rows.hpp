// Whole-body rows: every (collision body, obstacle) and (body, body) pair's signed distance,
// witness points, normal and gradient d distance / d q at the configuration of the robot's data
// (after computeJointJacobians). Used by robots._scene (robots.BodyScene) and by the compiled
// whole-body loops of planners._native, on the Python objects of one robots.BodyScene.
//
// Rows are ordered: first the scene's collision pairs (coal, through
// pinocchio::computeDistances): the filled obstacles, obstacle by obstacle and body by body,
// then the self pairs (two bodies of the robot); then the enclosures, enclosure by enclosure and
// body by body (hollow spheres: the clearance R - max ||x - c|| to each body's farthest point,
// over the points and swept radius that enclose the body). The scene's unchecked rows (allowed
// collisions) keep their index but are never computed: they read the scene's
// unchecked_distance, with zero points, normal and gradient.
#pragma once

#include <boost/python.hpp>

#include <algorithm>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <pinocchio/algorithm/geometry.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/collision/distance.hpp>
#include <pinocchio/geometry.hpp>

#include "armplan/bounds.hpp"
#include "armplan/support.hpp"

namespace armplan_native {

class BodyRows {
 public:
  // scene: a robots.BodyScene; its robot's model and data, its geometry model and data, and
  // its compiled description (row_joint, row_joint2, enclosure_center, enclosure_radius,
  // core_points, core_radius, unchecked) and unchecked_distance are read by name. Keeps the
  // Python objects alive.
  explicit BodyRows(const bp::object& scene)
      : keep_(bp::make_tuple(scene.attr("robot").attr("model"), scene.attr("robot").attr("data"),
                             scene.attr("geometry_model"), scene.attr("geometry_data"))),
        model_(extract_ref<Model>(keep_[0], "scene.robot.model")),
        data_(extract_ref<Data>(keep_[1], "scene.robot.data")),
        geometry_model_(extract_ref<pinocchio::GeometryModel>(keep_[2], "scene.geometry_model")),
        geometry_data_(extract_ref<pinocchio::GeometryData>(keep_[3], "scene.geometry_data")),
        jacobians_(static_cast<std::size_t>(model_.njoints),
                   pinocchio::Data::Matrix6x::Zero(6, model_.nv)),
        have_jacobian_(static_cast<std::size_t>(model_.njoints), 0) {
    const bp::object rows = scene.attr("rows");
    Array joint(rows.attr("row_joint"), "rows.row_joint", 'i', -1, false);
    row_joint_.assign(joint.i(), joint.i() + joint.size());
    Array joint2(rows.attr("row_joint2"), "rows.row_joint2", 'i', joint.size(), false);
    row_joint2_.assign(joint2.i(), joint2.i() + joint2.size());
    for (const std::vector<long long>* joints : {&row_joint_, &row_joint2_})
      for (const long long j : *joints)
        if (j < 0 || j >= model_.njoints)
          raise(PyExc_ValueError, "joint " + std::to_string(j) + " is not a joint of the model");
    n_filled_ = geometry_model_.collisionPairs.size();
    if (geometry_data_.distanceResults.size() != n_filled_ ||
        geometry_data_.distanceRequests.size() != n_filled_)
      raise(PyExc_ValueError, "geometry_data does not belong to geometry_model");
    // Signed distances within the scene's tolerance; compute() resets the guess every call.
    const double tolerance = bp::extract<double>(scene.attr("gjk_tolerance"))();
    for (coal::DistanceRequest& request : geometry_data_.distanceRequests) {
      request.enable_signed_distance = true;
      request.gjk_tolerance = tolerance;
      request.epa_tolerance = tolerance;
      request.gjk_initial_guess = coal::GJKInitialGuess::CachedGuess;
    }
    n_bodies_ = bp::extract<std::size_t>(scene.attr("n_bodies"))();
    Array radius(rows.attr("enclosure_radius"), "rows.enclosure_radius", 'd', -1, false);
    Array center(rows.attr("enclosure_center"), "rows.enclosure_center", 'd', 3 * radius.size(),
                 false);
    for (Py_ssize_t e = 0; e < radius.size(); ++e) {
      enclosure_radius_.push_back(radius.f()[e]);
      enclosure_center_.emplace_back(center.f()[3 * e], center.f()[3 * e + 1],
                                     center.f()[3 * e + 2]);
    }
    const bp::object points = rows.attr("core_points");
    Array core_radius(rows.attr("core_radius"), "rows.core_radius", 'd', n_bodies_, false);
    if (static_cast<std::size_t>(bp::len(points)) != n_bodies_)
      raise(PyExc_ValueError, "rows.core_points must have one entry per body");
    for (std::size_t b = 0; b < n_bodies_; ++b) {
      Array pts(points[b], "rows.core_points[b]", 'd', -1, false, 3);
      std::vector<Eigen::Vector3d> local;
      for (Py_ssize_t k = 0; k < pts.size() / 3; ++k)
        local.emplace_back(pts.f()[3 * k], pts.f()[3 * k + 1], pts.f()[3 * k + 2]);
      core_local_.push_back(local);
      core_radius_.push_back(core_radius.f()[b]);
    }
    const std::size_t expected = n_filled_ + enclosure_radius_.size() * n_bodies_;
    if (row_joint_.size() != expected)
      raise(PyExc_ValueError, "rows.row_joint must have " + std::to_string(expected) + " rows");
    // The first enclosure's rows hold every body's joint, body by body.
    if (!enclosure_radius_.empty())
      body_joint_.assign(row_joint_.begin() + static_cast<std::ptrdiff_t>(n_filled_),
                         row_joint_.begin() + static_cast<std::ptrdiff_t>(n_filled_ + n_bodies_));
    // The rows left out: never given to coal (computeDistances skips an inactive pair).
    Array unchecked(rows.attr("unchecked"), "rows.unchecked", 'i', -1, false);
    unchecked_.assign(row_joint_.size(), 0);
    for (Py_ssize_t k = 0; k < unchecked.size(); ++k) {
      const long long r = unchecked.i()[k];
      if (r < 0 || r >= static_cast<long long>(row_joint_.size()))
        raise(PyExc_ValueError, "unchecked row " + std::to_string(r) + " is not a row");
      unchecked_[static_cast<std::size_t>(r)] = 1;
      skipped_.push_back(static_cast<std::size_t>(r));
      if (static_cast<std::size_t>(r) < n_filled_)
        geometry_data_.activeCollisionPairs[static_cast<std::size_t>(r)] = false;
    }
    unchecked_distance_ = bp::extract<double>(scene.attr("unchecked_distance"))();
    bounds();
  }

  std::size_t n_rows() const { return row_joint_.size(); }
  Py_ssize_t nv() const { return model_.nv; }
  const Model& model() const { return model_; }
  Data& data() const { return data_; }

  // Every row at the configuration of the data: distance (n,), body point p1, obstacle (or
  // second body) point p2 and normal (n, 3, row-major) and gradient (n, nv, row-major; left
  // out when null: then only the joint placements of the data need to be current).
  //
  // With `cutoff` (n,), a pair whose bounding volumes (the body's bounding sphere against the
  // obstacle's world AABB, or two bodies' spheres) are at least cutoff[r] apart is not given
  // to coal: its distance is that bound (at most its true distance), its points, normal and
  // gradient zero. The smallest distance stays exact: a pair left out whose bound is below the
  // smallest distance computed is computed too.
  void compute(double* dist, double* p1, double* p2, double* normal, double* gradient,
               const double* cutoff = nullptr) {
    using Row3 = Eigen::Map<Eigen::Vector3d>;
    if (n_filled_ && cutoff != nullptr) {
      pinocchio::updateGeometryPlacements(model_, data_, geometry_model_, geometry_data_);
      double best = std::numeric_limits<double>::infinity();
      culled_.clear();
      for (std::size_t k = 0; k < n_filled_; ++k) {
        if (unchecked_[k]) continue;
        const double bound = pair_bound(k, cutoff[k]);
        if (bound >= cutoff[k]) {
          culled_.emplace_back(bound, k);
          continue;
        }
        best = std::min(best, pair_distance(k, dist, p1, p2, normal));
      }
      for (const auto& [bound, k] : culled_) {
        if (bound < best) {
          best = std::min(best, pair_distance(k, dist, p1, p2, normal));
          continue;
        }
        dist[k] = bound;
        Row3(p1 + 3 * k).setZero();
        Row3(p2 + 3 * k).setZero();
        Row3(normal + 3 * k).setZero();
      }
    } else if (n_filled_) {
      pinocchio::updateGeometryPlacements(model_, data_, geometry_model_, geometry_data_);
      // Every GJK starts from the same guess (the default direction and support vertices):
      // the solve writes its result's guess back into the request, and a configuration's
      // distances would otherwise depend on the configurations computed before it.
      for (coal::DistanceRequest& request : geometry_data_.distanceRequests) {
        request.gjk_initial_guess = coal::GJKInitialGuess::CachedGuess;
        request.cached_gjk_guess = coal::Vec3s(1, 0, 0);
        request.cached_support_func_guess.setZero();
      }
      pinocchio::computeDistances(geometry_model_, geometry_data_);
      for (std::size_t k = 0; k < n_filled_; ++k) {
        const coal::DistanceResult& res = geometry_data_.distanceResults[k];
        dist[k] = res.min_distance;
        Row3(p1 + 3 * k) = res.nearest_points[0];
        Row3(p2 + 3 * k) = res.nearest_points[1];
        Row3(normal + 3 * k) = res.normal;
      }
    }
    if (!enclosure_radius_.empty()) enclosures(dist, p1, p2, normal);
    for (const std::size_t r : skipped_) {
      dist[r] = unchecked_distance_;
      Row3(p1 + 3 * r).setZero();
      Row3(p2 + 3 * r).setZero();
      Row3(normal + 3 * r).setZero();
    }
    if (gradient != nullptr) gradients(p1, p2, normal, gradient);
  }

 private:
  // The bounding volumes: each body's sphere in its joint's frame (around its core points),
  // each obstacle's world AABB (obstacles are fixed to the universe), and each geometry's
  // local AABB (its box, placed at the geometry's placement).
  void bounds() {
    for (const pinocchio::GeometryObject& object : geometry_model_.geometryObjects) {
      const auto [center, half] = local_box(*object.geometry);
      box_center_.push_back(center);
      box_half_.push_back(half);
    }
    for (std::size_t b = 0; b < n_bodies_; ++b) {
      const Ball ball = ball_around(core_local_[b], core_radius_[b]);
      sphere_center_.push_back(ball.center);
      sphere_radius_.push_back(ball.radius);
      sphere_joint_.push_back(geometry_model_.geometryObjects[b].parentJoint);
    }
    for (std::size_t g = n_bodies_; g < geometry_model_.geometryObjects.size(); ++g) {
      const pinocchio::SE3& placement = geometry_model_.geometryObjects[g].placement;
      const Eigen::Vector3d center = placement.act(box_center_[g]);
      const Eigen::Vector3d half = placement.rotation().cwiseAbs() * box_half_[g];
      obstacle_lo_.push_back(center - half);
      obstacle_hi_.push_back(center + half);
    }
  }

  // A lower bound on pair k's distance (when positive) at the data's joint and geometry
  // placements: the bounding spheres' (or the sphere's and the obstacle's AABB), then, if that
  // is below `enough`, the larger of it and the gap between the two geometries' boxes.
  double pair_bound(std::size_t k, double enough) const {
    const pinocchio::CollisionPair& pair = geometry_model_.collisionPairs[k];
    const auto sphere = [&](std::size_t b) {
      return data_.oMi[sphere_joint_[b]].act(sphere_center_[b]);
    };
    const Eigen::Vector3d c = sphere(pair.first);
    double bound;
    if (pair.second >= n_bodies_) {
      const std::size_t o = pair.second - n_bodies_;
      bound = point_box_distance(c, obstacle_lo_[o], obstacle_hi_[o]) - sphere_radius_[pair.first];
    } else {
      bound = (c - sphere(pair.second)).norm() - sphere_radius_[pair.first] -
              sphere_radius_[pair.second];
    }
    if (bound >= enough) return bound;
    const auto box = [&](std::size_t g) {
      const pinocchio::SE3& placed = geometry_data_.oMg[g];
      return OrientedBox{placed.act(box_center_[g]), placed.rotation(), box_half_[g]};
    };
    return std::max(bound, box_gap(box(pair.first), box(pair.second)));
  }

  // Pair k's signed distance by coal (from the same initial guess every time), written into
  // row k; returns it.
  double pair_distance(std::size_t k, double* dist, double* p1, double* p2, double* normal) {
    using Row3 = Eigen::Map<Eigen::Vector3d>;
    coal::DistanceRequest& request = geometry_data_.distanceRequests[k];
    request.gjk_initial_guess = coal::GJKInitialGuess::CachedGuess;
    request.cached_gjk_guess = coal::Vec3s(1, 0, 0);
    request.cached_support_func_guess.setZero();
    const coal::DistanceResult& res = pinocchio::computeDistance(geometry_model_, geometry_data_, k);
    dist[k] = res.min_distance;
    Row3(p1 + 3 * k) = res.nearest_points[0];
    Row3(p2 + 3 * k) = res.nearest_points[1];
    Row3(normal + 3 * k) = res.normal;
    return dist[k];
  }

  // The clearance of each body's farthest point from each enclosure's center.
  void enclosures(double* dist, double* p1, double* p2, double* normal) {
    using Row3 = Eigen::Map<Eigen::Vector3d>;
    world_.resize(n_bodies_);
    for (std::size_t b = 0; b < n_bodies_; ++b) {
      const pinocchio::SE3& placement = data_.oMi[static_cast<std::size_t>(body_joint_[b])];
      world_[b].clear();
      for (const Eigen::Vector3d& x : core_local_[b])
        world_[b].push_back(placement.rotation() * x + placement.translation());
    }
    for (std::size_t e = 0; e < enclosure_radius_.size(); ++e) {
      const Eigen::Vector3d& c = enclosure_center_[e];
      const double radius = enclosure_radius_[e];
      for (std::size_t b = 0; b < n_bodies_; ++b) {
        std::size_t far = 0;
        double far_norm = -1.0;
        for (std::size_t k = 0; k < world_[b].size(); ++k) {
          const double norm = (world_[b][k] - c).norm();
          if (norm > far_norm) far_norm = norm, far = k;
        }
        const Eigen::Vector3d offset = world_[b][far] - c;
        const Eigen::Vector3d u =
            far_norm > 0.0 ? Eigen::Vector3d(offset / far_norm) : Eigen::Vector3d::UnitX();
        const std::size_t row = n_filled_ + e * n_bodies_ + b;
        dist[row] = radius - far_norm - core_radius_[b];
        Row3(p1 + 3 * row) = world_[b][far] + core_radius_[b] * u;
        Row3(p2 + 3 * row) = c + radius * u;
        Row3(normal + 3 * row) = u;
      }
    }
  }

  // The Jacobian of joint j in LOCAL_WORLD_ALIGNED, read from the data once per compute()
  // (zero for the universe, joint 0, which does not move).
  const pinocchio::Data::Matrix6x& jacobian(long long j) {
    const auto k = static_cast<std::size_t>(j);
    if (!have_jacobian_[k]) {
      if (j > 0)
        pinocchio::getJointJacobian(model_, data_, static_cast<pinocchio::JointIndex>(j),
                                    pinocchio::LOCAL_WORLD_ALIGNED, jacobians_[k]);
      have_jacobian_[k] = 1;
    }
    return jacobians_[k];
  }

  // gradient[r] = -n_r^T v_j1(p1_r) + n_r^T v_j2(p2_r), v_j(p) = J_v - [p - o_j]x J_w the
  // velocity Jacobian of a point p moving with joint j: j1 the joint of row r's (first) body,
  // j2 that of its second body (0 for an obstacle: no second term), n the unit normal from the
  // first object toward the second, p1, p2 the witness points on them, J the joint's Jacobian
  // in LOCAL_WORLD_ALIGNED and o_j its origin. A body fixed to the universe (j1 = 0) gives a
  // zero first term.
  void gradients(const double* p1, const double* p2, const double* normal, double* gradient) {
    std::fill(have_jacobian_.begin(), have_jacobian_.end(), 0);
    const Py_ssize_t nv = model_.nv;
    for (std::size_t r = 0; r < row_joint_.size(); ++r) {
      const long long j = row_joint_[r];
      const pinocchio::Data::Matrix6x& jac = jacobian(j);
      const Eigen::Map<const Eigen::Vector3d> nr(normal + 3 * r);
      const Eigen::Vector3d lever = Eigen::Map<const Eigen::Vector3d>(p1 + 3 * r) -
                                    data_.oMi[static_cast<std::size_t>(j)].translation();
      const Eigen::Vector3d turn = nr.cross(lever);
      Eigen::Map<Eigen::RowVectorXd> out(gradient + r * nv, nv);
      out.noalias() = -nr.transpose() * jac.topRows<3>();
      out.noalias() += turn.transpose() * jac.bottomRows<3>();
      const long long j2 = row_joint2_[r];
      if (j2 == 0) continue;
      const pinocchio::Data::Matrix6x& jac2 = jacobian(j2);
      const Eigen::Vector3d lever2 = Eigen::Map<const Eigen::Vector3d>(p2 + 3 * r) -
                                     data_.oMi[static_cast<std::size_t>(j2)].translation();
      const Eigen::Vector3d turn2 = nr.cross(lever2);
      out.noalias() += nr.transpose() * jac2.topRows<3>();
      out.noalias() -= turn2.transpose() * jac2.bottomRows<3>();
    }
  }

  bp::tuple keep_;  // the Python objects whose C++ objects these rows use
  const Model& model_;
  Data& data_;
  const pinocchio::GeometryModel& geometry_model_;
  pinocchio::GeometryData& geometry_data_;
  std::vector<long long> row_joint_, row_joint2_, body_joint_;
  std::size_t n_filled_ = 0, n_bodies_ = 0;
  std::vector<double> enclosure_radius_, core_radius_;
  std::vector<Eigen::Vector3d> enclosure_center_;
  std::vector<std::vector<Eigen::Vector3d>> core_local_, world_;
  std::vector<pinocchio::Data::Matrix6x> jacobians_;  // per joint, valid where have_jacobian_
  std::vector<char> have_jacobian_;
  std::vector<Eigen::Vector3d> sphere_center_, obstacle_lo_, obstacle_hi_, box_center_, box_half_;
  std::vector<double> sphere_radius_;
  std::vector<pinocchio::JointIndex> sphere_joint_;
  std::vector<std::pair<double, std::size_t>> culled_;
  std::vector<char> unchecked_;       // per row: left out of the checks
  std::vector<std::size_t> skipped_;  // those rows, in order
  double unchecked_distance_ = 0.0;   // what they read [m]
};

}  // namespace armplan_native
