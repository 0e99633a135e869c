// Whole-body rows: every (collision body, obstacle) pair's signed distance, witness points,
// normal and gradient d distance / d q at the configuration of the robot's data (after
// computeJointJacobians). Used by robots._scene (robots.BodyScene) and by the compiled
// whole-body loops of planners._native, on the Python objects of one robots.BodyScene.
//
// Rows are ordered obstacle by obstacle, body by body: first the filled obstacles (coal,
// through pinocchio::computeDistances on the scene's collision pairs), then the enclosures
// (hollow spheres: the clearance R - max ||x - c|| to each body's farthest point, over the
// points and swept radius that enclose the body).
#pragma once

#include <boost/python.hpp>

#include <string>
#include <vector>

#include <pinocchio/algorithm/geometry.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/collision/distance.hpp>
#include <pinocchio/geometry.hpp>

#include "armplan/support.hpp"

namespace armplan_native {

class BodyRows {
 public:
  // scene: a robots.BodyScene; its robot's model and data, its geometry model and data, and
  // its compiled description (row_joint, enclosure_center, enclosure_radius, core_points,
  // core_radius) are read by name. Keeps the Python objects alive.
  explicit BodyRows(const bp::object& scene)
      : keep_(bp::make_tuple(scene.attr("robot").attr("model"), scene.attr("robot").attr("data"),
                             scene.attr("geometry_model"), scene.attr("geometry_data"))),
        model_(extract_ref<Model>(keep_[0], "scene.robot.model")),
        data_(extract_ref<Data>(keep_[1], "scene.robot.data")),
        geometry_model_(extract_ref<pinocchio::GeometryModel>(keep_[2], "scene.geometry_model")),
        geometry_data_(extract_ref<pinocchio::GeometryData>(keep_[3], "scene.geometry_data")),
        jacobian_(6, model_.nv) {
    const bp::object rows = scene.attr("rows");
    Array joint(rows.attr("row_joint"), "rows.row_joint", 'i', -1, false);
    row_joint_.assign(joint.i(), joint.i() + joint.size());
    for (const long long j : row_joint_)
      if (j < 0 || j >= model_.njoints)
        raise(PyExc_ValueError, "joint " + std::to_string(j) + " is not a joint of the model");
    n_filled_ = geometry_model_.collisionPairs.size();
    if (geometry_data_.distanceResults.size() != n_filled_)
      raise(PyExc_ValueError, "geometry_data does not belong to geometry_model");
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
      body_joint_.push_back(row_joint_.empty() ? 0 : row_joint_[b % row_joint_.size()]);
    }
    const std::size_t expected = n_filled_ + enclosure_radius_.size() * n_bodies_;
    if (row_joint_.size() != expected)
      raise(PyExc_ValueError, "rows.row_joint must have " + std::to_string(expected) + " rows");
  }

  std::size_t n_rows() const { return row_joint_.size(); }
  Py_ssize_t nv() const { return model_.nv; }
  const Model& model() const { return model_; }
  Data& data() const { return data_; }

  // Every row at the configuration of the data: distance (n,), body point p1, obstacle point
  // p2 and normal (n, 3, row-major) and gradient (n, nv, row-major).
  void compute(double* dist, double* p1, double* p2, double* normal, double* gradient) {
    using Row3 = Eigen::Map<Eigen::Vector3d>;
    if (n_filled_) {
      pinocchio::updateGeometryPlacements(model_, data_, geometry_model_, geometry_data_);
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
    gradients(p1, normal, gradient);
  }

 private:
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

  // gradient[r] = -n_r^T (J_v - [p1_r - o_j]x J_w) for the body joint j of row r (zero for a
  // body fixed to the universe, j = 0): n the unit normal from the body toward the obstacle,
  // p1 the witness point on the body, J the joint's Jacobian in LOCAL_WORLD_ALIGNED and o_j its
  // origin.
  void gradients(const double* p1, const double* normal, double* gradient) {
    long long cached = -1;
    const Py_ssize_t nv = model_.nv;
    for (std::size_t r = 0; r < row_joint_.size(); ++r) {
      const long long j = row_joint_[r];
      if (j != cached) {
        jacobian_.setZero();  // the universe (joint 0) does not move
        if (j > 0)
          pinocchio::getJointJacobian(model_, data_, static_cast<pinocchio::JointIndex>(j),
                                      pinocchio::LOCAL_WORLD_ALIGNED, jacobian_);
        cached = j;
      }
      const Eigen::Map<const Eigen::Vector3d> nr(normal + 3 * r);
      const Eigen::Vector3d lever = Eigen::Map<const Eigen::Vector3d>(p1 + 3 * r) -
                                    data_.oMi[static_cast<std::size_t>(j)].translation();
      const Eigen::Vector3d turn = nr.cross(lever);
      Eigen::Map<Eigen::RowVectorXd> out(gradient + r * nv, nv);
      out.noalias() = -nr.transpose() * jacobian_.topRows<3>();
      out.noalias() += turn.transpose() * jacobian_.bottomRows<3>();
    }
  }

  bp::tuple keep_;  // the Python objects whose C++ objects these rows use
  const Model& model_;
  Data& data_;
  const pinocchio::GeometryModel& geometry_model_;
  pinocchio::GeometryData& geometry_data_;
  std::vector<long long> row_joint_, body_joint_;
  std::size_t n_filled_ = 0, n_bodies_ = 0;
  std::vector<double> enclosure_radius_, core_radius_;
  std::vector<Eigen::Vector3d> enclosure_center_;
  std::vector<std::vector<Eigen::Vector3d>> core_local_, world_;
  pinocchio::Data::Matrix6x jacobian_;
};

}  // namespace armplan_native
