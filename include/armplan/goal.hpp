// A goal's attractive term for the compiled loops, as goals/residual.py and
// planners/descent.py compute it: the error e of a pose (S log6(G^-1 M) with Jacobian
// S Jlog6 J_local), an orientation (its rotation rows), or a configuration (q - q_goal), and
// U_attr = ||e||^p with its joint-space gradient p ||e||^(p-2) J_e^T e. Position goals of the
// tool frame keep the task-space formulas of planners/_native.cpp's Kinematics.
#pragma once

#include <boost/python.hpp>

#include <cmath>
#include <limits>
#include <string>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/spatial.hpp>

#include "armplan/support.hpp"

namespace armplan_native {

// How far a point is from the goal; NaN for the parts a goal does not have.
struct GoalErrors {
  double position = std::numeric_limits<double>::quiet_NaN();     // [m]
  double orientation = std::numeric_limits<double>::quiet_NaN();  // [rad]
  double joint = std::numeric_limits<double>::quiet_NaN();        // largest |q_i - q_goal,i|
};

class GoalTerm {
 public:
  enum Kind { kPosition, kPose, kOrientation, kConfiguration };

  // spec: a planners.compiled.FieldSpec (goal_kind, goal, goal_rotation, goal_configuration,
  // orientation_weight); nv: the model's velocities.
  GoalTerm(const bp::object& spec, Py_ssize_t nv) : local_(6, nv), error_jacobian_(6, nv) {
    const std::string kind = bp::extract<std::string>(spec.attr("goal_kind"))();
    if (kind == "position") {
      kind_ = kPosition;
    } else if (kind == "pose") {
      kind_ = kPose;
    } else if (kind == "orientation") {
      kind_ = kOrientation;
    } else if (kind == "configuration") {
      kind_ = kConfiguration;
    } else {
      raise(PyExc_ValueError, "goal_kind must be position, pose, orientation or configuration");
    }
    Array g(spec.attr("goal"), "goal", 'd', 3, false);
    const Eigen::Vector3d position(g.f()[0], g.f()[1], g.f()[2]);
    if (kind_ == kPose || kind_ == kOrientation) {
      Array r(spec.attr("goal_rotation"), "goal_rotation", 'd', 9, false);
      Eigen::Matrix3d rotation;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) rotation(i, j) = r.f()[3 * i + j];
      inverse_ = pinocchio::SE3(rotation, kind_ == kPose ? position : Eigen::Vector3d::Zero())
                     .inverse();
      goal_position_ = position;
      weight_ = bp::extract<double>(spec.attr("orientation_weight"))();
    }
    if (kind_ == kConfiguration) {
      Array c(spec.attr("goal_configuration"), "goal_configuration", 'd', nv, false);
      configuration_ = Eigen::Map<const Eigen::VectorXd>(c.f(), nv);
    }
  }

  Kind kind() const { return kind_; }

  // U_attr and its joint gradient at q, from data after computeJointJacobians and
  // updateFramePlacements; the position goal is not computed here.
  void compute(const Model& model, Data& data, pinocchio::FrameIndex frame,
               const Eigen::Ref<const Eigen::VectorXd>& q, int power, double& value,
               Eigen::VectorXd& gradient, GoalErrors& errors) {
    const Py_ssize_t nv = model.nv;
    errors = GoalErrors();
    Eigen::VectorXd e;
    if (kind_ == kConfiguration) {
      e = q - configuration_;
      errors.joint = e.cwiseAbs().maxCoeff();
      finish(e, Eigen::MatrixXd::Identity(nv, nv), power, value, gradient);
      return;
    }
    const pinocchio::SE3& placement = data.oMf[frame];
    const pinocchio::SE3 error = inverse_ * placement;
    const Eigen::Matrix<double, 6, 1> log = pinocchio::log6(error).toVector();
    Eigen::Matrix<double, 6, 6> jlog;
    pinocchio::Jlog6(error, jlog);
    local_.setZero();
    pinocchio::getFrameJacobian(model, data, frame, pinocchio::LOCAL, local_);
    error_jacobian_.noalias() = jlog * local_;
    errors.orientation = log.tail<3>().norm();
    if (kind_ == kOrientation) {
      e = weight_ * log.tail<3>();
      finish(e, weight_ * error_jacobian_.bottomRows<3>(), power, value, gradient);
      return;
    }
    errors.position = (placement.translation() - goal_position_).norm();
    e = log;
    e.tail<3>() *= weight_;
    error_jacobian_.bottomRows<3>() *= weight_;
    finish(e, error_jacobian_, power, value, gradient);
  }

 private:
  static void finish(const Eigen::VectorXd& e, const Eigen::MatrixXd& jacobian, int power,
                     double& value, Eigen::VectorXd& gradient) {
    const double norm = std::sqrt(e.dot(e));
    if (power == 2) {
      value = norm * norm;
      gradient.noalias() = 2.0 * (jacobian.transpose() * e);
    } else if (norm == 0.0) {
      value = 0.0;
      gradient.setZero();
    } else {
      value = norm;
      gradient.noalias() = (jacobian.transpose() * e) / norm;
    }
  }

  Kind kind_ = kPosition;
  pinocchio::SE3 inverse_ = pinocchio::SE3::Identity();
  Eigen::Vector3d goal_position_ = Eigen::Vector3d::Zero();
  double weight_ = 1.0;
  Eigen::VectorXd configuration_;
  pinocchio::Data::Matrix6x local_, error_jacobian_;
};

}  // namespace armplan_native
