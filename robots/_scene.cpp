// robots._scene: the per-step work of robots.BodyScene.distances (wrapped by robots/scene.py).
//
// filled_rows updates the geometry placements from the robot's data, runs coal on every
// collision pair and reads each pair's signed distance, witness points and normal into arrays;
// pair_gradients gives every row's d distance / d q from the joint Jacobians already in the
// data (computeJointJacobians, done by robots.Robot.kinematics). The objects are the
// Python ones (pinocchio Model, Data, GeometryModel, GeometryData), not copies.

#include <Python.h>

#include <boost/python.hpp>

#include <string>

#include <pinocchio/algorithm/geometry.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/collision/distance.hpp>
#include <pinocchio/geometry.hpp>

#include "armplan/support.hpp"

namespace bp = boost::python;

namespace {

using armplan_native::Array;
using armplan_native::extract_ref;
using armplan_native::raise;
using armplan_native::Data;
using armplan_native::Model;
using Row3 = Eigen::Map<Eigen::Vector3d>;

// Rows 0..n_pairs-1 of dist (n,), p1, p2, normal (n, 3), n >= the number of collision pairs.
void filled_rows(const bp::object& model_obj, const bp::object& data_obj,
                 const bp::object& geometry_model_obj, const bp::object& geometry_data_obj,
                 const bp::object& dist_obj, const bp::object& p1_obj, const bp::object& p2_obj,
                 const bp::object& normal_obj) {
  const Model& model = extract_ref<Model>(model_obj, "model");
  Data& data = extract_ref<Data>(data_obj, "data");
  const auto& geometry_model = extract_ref<pinocchio::GeometryModel>(geometry_model_obj,
                                                                     "geometry_model");
  auto& geometry_data = extract_ref<pinocchio::GeometryData>(geometry_data_obj, "geometry_data");
  Array dist(dist_obj, "dist", 'd', -1, true);
  const Py_ssize_t n = dist.size();
  Array p1(p1_obj, "p1", 'd', 3 * n, true, 3);
  Array p2(p2_obj, "p2", 'd', 3 * n, true, 3);
  Array normal(normal_obj, "normal", 'd', 3 * n, true, 3);
  const std::size_t pairs = geometry_model.collisionPairs.size();
  if (geometry_data.distanceResults.size() != pairs)
    raise(PyExc_ValueError, "geometry_data does not belong to geometry_model");
  if (static_cast<std::size_t>(n) < pairs)
    raise(PyExc_ValueError, "dist must have at least " + std::to_string(pairs) +
                                " rows, got " + std::to_string(n));
  pinocchio::updateGeometryPlacements(model, data, geometry_model, geometry_data);
  pinocchio::computeDistances(geometry_model, geometry_data);
  for (std::size_t k = 0; k < pairs; ++k) {
    const coal::DistanceResult& res = geometry_data.distanceResults[k];
    dist.f()[k] = res.min_distance;
    Row3(p1.f() + 3 * k) = res.nearest_points[0];
    Row3(p2.f() + 3 * k) = res.nearest_points[1];
    Row3(normal.f() + 3 * k) = res.normal;
  }
}

// gradient[r] = -n_r^T (J_v - [p1_r - o_j]x J_w) for the body joint j = joint[r] of row r
// (zero for a body fixed to the universe, j = 0):
// n the unit normal from the body toward the obstacle, p1 the witness point on the body, J the
// joint's Jacobian in LOCAL_WORLD_ALIGNED and o_j its origin.
void pair_gradients(const bp::object& model_obj, const bp::object& data_obj,
                    const bp::object& joint_obj, const bp::object& p1_obj,
                    const bp::object& normal_obj, const bp::object& gradient_obj) {
  const Model& model = extract_ref<Model>(model_obj, "model");
  Data& data = extract_ref<Data>(data_obj, "data");
  Array joint(joint_obj, "joint", 'i', -1, false);
  const Py_ssize_t n = joint.size();
  Array p1(p1_obj, "p1", 'd', 3 * n, false, 3);
  Array normal(normal_obj, "normal", 'd', 3 * n, false, 3);
  Array gradient(gradient_obj, "gradient", 'd', n * model.nv, true, model.nv);
  for (Py_ssize_t r = 0; r < n; ++r) {
    const long long j = joint.i()[r];
    if (j < 0 || j >= model.njoints)
      raise(PyExc_ValueError, "joint " + std::to_string(j) + " is not a joint of the model");
  }
  Eigen::Matrix<double, 6, Eigen::Dynamic> jac(6, model.nv);
  long long cached = -1;
  for (Py_ssize_t r = 0; r < n; ++r) {
    const long long j = joint.i()[r];
    if (j != cached) {
      jac.setZero();  // the universe (joint 0) does not move
      if (j > 0)
        pinocchio::getJointJacobian(model, data, static_cast<pinocchio::JointIndex>(j),
                                    pinocchio::LOCAL_WORLD_ALIGNED, jac);
      cached = j;
    }
    const Eigen::Map<const Eigen::Vector3d> nr(normal.f() + 3 * r);
    const Eigen::Vector3d lever =
        Eigen::Map<const Eigen::Vector3d>(p1.f() + 3 * r) - data.oMi[j].translation();
    const Eigen::Vector3d turn = nr.cross(lever);
    Eigen::Map<Eigen::RowVectorXd> out(gradient.f() + r * model.nv, model.nv);
    out.noalias() = -nr.transpose() * jac.topRows<3>();
    out.noalias() += turn.transpose() * jac.bottomRows<3>();
  }
}

}  // namespace

BOOST_PYTHON_MODULE(_scene) {
  bp::def("filled_rows", &filled_rows,
          "Placements, coal distances and every pair's distance, witness points and normal.");
  bp::def("pair_gradients", &pair_gradients,
          "Every row's distance gradient from the joint Jacobians in the data.");
}
