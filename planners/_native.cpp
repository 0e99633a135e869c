// planners._native: compiled step loops of the planners and the QP solver (wrapped by
// planners/compiled.py and planners/osqp_backend.py).
//
// A field evaluates a configuration into a Point: the same Pinocchio kinematics as
// robots.Robot.kinematics, the protected rows (the tool point against the coal objects of
// planners.world.DistanceField, or every body through the rows of robots.BodyScene, both taken
// from Python, not rebuilt, with the margin taken off as barrier values h = d - margin), the
// goal's attractive term (a tool position, or include/armplan/goal.hpp's pose, orientation and
// configuration goals) and the potentials of planners/potentials.py. GradientLoop and
// ClfCbfLoop run the descent loop of planners/descent.py over a field; ClfCbfLoop fills the QP
// of planners/qp.py block by block, as the layout's blocks say, and solves it with the scheme of
// include/armplan/osqp_qp.hpp. The loops stop at the first point where any stopping rule of the
// Python loop could apply (the no-progress rule of planners/no_progress.py included: both loops
// keep the best goal error of every point in the path buffer) and leave that point to it, which
// evaluates it and words the verdict.
//
// sweep_point_spheres runs the batched sweep of planners/sweep.py over every cell at once,
// with the closed-form distances of a point to spheres; its Stop codes are exported.
//
// The loops release the GIL while they step (each OSQP solve takes it back: see
// include/armplan/osqp_qp.hpp).

#include <Python.h>

#include <boost/python.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <coal/collision_data.h>
#include <coal/distance.h>
#include <coal/shape/geometric_shapes.h>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>

#include "armplan/body_rows.hpp"
#include "armplan/goal.hpp"
#include "armplan/osqp_qp.hpp"
#include "armplan/support.hpp"

namespace bp = boost::python;

namespace {

using armplan_native::Array;
using armplan_native::BodyRows;
using armplan_native::Data;
using armplan_native::extract_ref;
using armplan_native::GoalErrors;
using armplan_native::GoalTerm;
using armplan_native::Model;
using armplan_native::OsqpQp;
using armplan_native::QpOutcome;
using armplan_native::NoGil;
using armplan_native::raise;
using Clock = std::chrono::steady_clock;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// cancel: None, or a planners.cancel.CancelFlag's one-value int64 array, set (non-zero) from
// another thread to stop the plan; the loops read it once per step, as they read the clock.
class CancelCheck {
 public:
  explicit CancelCheck(const bp::object& cancel) {
    if (!cancel.is_none()) {
      array_ = std::make_unique<Array>(cancel, "cancel", 'i', 1, false);
      flag_ = array_->i();
    }
  }
  bool requested() const {
    return flag_ != nullptr && __atomic_load_n(flag_, __ATOMIC_RELAXED) != 0;
  }

 private:
  std::unique_ptr<Array> array_;
  const long long* flag_ = nullptr;
};

// seconds: None (no deadline) or the time left [s].
Clock::time_point deadline_after(const bp::object& seconds) {
  if (seconds.is_none()) return Clock::time_point::max();
  const double left = bp::extract<double>(seconds)();
  if (std::isnan(left)) raise(PyExc_ValueError, "seconds must be None or a number");
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(
                            std::chrono::duration<double>(std::max(left, 0.0)));
}

template <class T>
T get(const bp::object& obj, const char* name) {
  return bp::extract<T>(obj.attr(name))();
}

// Everything the loops read at one configuration.
struct Point {
  Eigen::Vector3d position;                        // tool position [m]
  Eigen::Matrix<double, 3, Eigen::Dynamic> jacobian;  // tool Jacobian, (3, nv)
  double attractive = 0.0;                         // U_attr
  Eigen::Vector3d attractive_gradient;             // grad U_attr in task space (position goals)
  Eigen::VectorXd attractive_joint;                // grad U_attr in joint space, (nv,)
  GoalErrors errors;                               // how far the goal is
  double value = 0.0;                              // the planned potential
  Eigen::VectorXd gradient;                        // its joint-space gradient, (nv,)
  double minimum = kInf;                           // smallest protected distance [m]
  Eigen::VectorXd distance;                        // barrier values d - margin, (n,) [m]
  RowMatrix barrier;                               // their joint-space gradients, (n, nv)
  std::vector<char> active;                        // rows the QP enforces, (n,)
};

// The robot's kinematics and the goal's attractive potential (planners.potentials.Attractive
// for a position of the tool frame, include/armplan/goal.hpp for the other goals).
class Kinematics {
 public:
  explicit Kinematics(const bp::object& spec)
      : keep_(bp::make_tuple(spec.attr("model"), spec.attr("data"))),
        model_(extract_ref<Model>(keep_[0], "spec.model")),
        data_(extract_ref<Data>(keep_[1], "spec.data")),
        power_(get<int>(spec, "power")),
        task_dim_(get<int>(spec, "task_dim")),
        jacobian6_(6, model_.nv),
        goal_term_(spec, model_.nv) {
    const int frame = get<int>(spec, "frame_id");
    if (frame < 0 || frame >= model_.nframes)
      raise(PyExc_ValueError, "frame_id is not a frame of the model");
    frame_id_ = static_cast<pinocchio::FrameIndex>(frame);
    if (power_ != 1 && power_ != 2) raise(PyExc_ValueError, "power must be 1 or 2");
    if (task_dim_ < 1 || task_dim_ > 3) raise(PyExc_ValueError, "task_dim must be 1, 2 or 3");
    if (model_.nq != model_.nv) raise(PyExc_ValueError, "the model must have nq == nv");
    Array g(spec.attr("goal"), "goal", 'd', 3, false);
    goal_ = Eigen::Vector3d(g.f()[0], g.f()[1], g.f()[2]);
  }

  Py_ssize_t nv() const { return model_.nv; }
  int task_dim() const { return task_dim_; }
  int power() const { return power_; }
  bool task_space_goal() const { return goal_term_.kind() == GoalTerm::kPosition; }
  const Model& model() const { return model_; }
  Data& data() const { return data_; }

  // As robots.Robot.kinematics; false for a non-finite configuration or tool position.
  bool compute(const Eigen::Ref<const Eigen::VectorXd>& q, Point& pt) {
    pinocchio::computeJointJacobians(model_, data_, q);
    pinocchio::updateFramePlacements(model_, data_);
    jacobian6_.setZero();
    pinocchio::getFrameJacobian(model_, data_, frame_id_, pinocchio::LOCAL_WORLD_ALIGNED,
                                jacobian6_);
    pt.position = data_.oMf[frame_id_].translation();
    pt.jacobian = jacobian6_.topRows<3>();
    if (!q.allFinite() || !pt.position.allFinite()) return false;
    if (!task_space_goal()) {
      goal_term_.compute(model_, data_, frame_id_, q, power_, pt.attractive, pt.attractive_joint,
                         pt.errors);
      pt.attractive_gradient.setZero();
      return true;
    }
    const Eigen::Vector3d e = pt.position - goal_;
    const double dist = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    pt.errors = GoalErrors();
    pt.errors.position = dist;
    if (power_ == 2) {
      pt.attractive = dist * dist;
      pt.attractive_gradient = 2.0 * e;
    } else if (dist == 0.0) {
      pt.attractive = 0.0;
      pt.attractive_gradient.setZero();
    } else {
      pt.attractive = dist;
      pt.attractive_gradient = e / dist;
    }
    pt.attractive_joint.noalias() = pt.jacobian.transpose() * pt.attractive_gradient;
    return true;
  }

 private:
  bp::tuple keep_;
  const Model& model_;
  Data& data_;
  pinocchio::FrameIndex frame_id_ = 0;
  int power_, task_dim_;
  Eigen::Vector3d goal_;
  pinocchio::Data::Matrix6x jacobian6_;
  GoalTerm goal_term_;
};

// What a plan keeps clear: fills a Point at a configuration.
class Field {
 public:
  explicit Field(const bp::object& spec)
      : kinematics_(spec), weight_(get<double>(spec, "weight")), margin_(get<double>(spec, "margin")) {
    if (!(std::isfinite(margin_) && margin_ >= 0.0))
      raise(PyExc_ValueError, "margin must be a finite number >= 0");
  }
  virtual ~Field() = default;
  Field(const Field&) = delete;
  Field& operator=(const Field&) = delete;

  // Kinematics, rows and potentials at q. False where the Python loop must look: a
  // non-finite configuration or tool position, or a protected distance that is not > 0.
  virtual bool evaluate(const Eigen::Ref<const Eigen::VectorXd>& q, Point& pt) = 0;
  virtual std::size_t n_rows() const = 0;

  Py_ssize_t nv() const { return kinematics_.nv(); }
  int task_dim() const { return kinematics_.task_dim(); }
  // ||e|| of the goal's residual at pt, from U_attr = ||e||^p (planners.no_progress.goal_error).
  double goal_error(const Point& pt) const {
    return kinematics_.power() == 1 ? pt.attractive : std::sqrt(pt.attractive);
  }
  const Model& model() const { return kinematics_.model(); }

  // Strict (the loops): a protected distance that is not > 0 stops the evaluation. Not strict
  // (the safety filter): any finite distance is a row, even inside the margin.
  void set_strict(bool strict) { strict_ = strict; }

  Point point() const {
    Point pt;
    pt.jacobian.resize(3, nv());
    pt.attractive_joint.resize(nv());
    pt.gradient.resize(nv());
    pt.distance.resize(static_cast<Py_ssize_t>(n_rows()));
    pt.barrier.resize(static_cast<Py_ssize_t>(n_rows()), nv());
    pt.active.assign(n_rows(), 1);
    return pt;
  }

 protected:
  // Whether a barrier value h is a row to keep: finite, and > 0 when strict.
  bool usable(double h) const { return std::isfinite(h) && (!strict_ || h > 0.0); }

  Kinematics kinematics_;
  double weight_;
  double margin_;  // [m]: the barrier values are d - margin
  bool strict_ = true;
};

// The tool point among the obstacles of a planners.world.DistanceField (planners.world
// clearance, planners.potentials.Repulsive summed in task space, then pulled back).
class ToolField : public Field {
 public:
  // spec: a planners.compiled.FieldSpec with query (a planners.world.CoalQuery) and
  // influence; rows: whether to fill the barrier's joint-space gradients (the QP's rows).
  ToolField(const bp::object& spec, bool rows)
      : Field(spec), rows_(rows) {
    const bp::object query = spec.attr("query");
    keep_ = bp::make_tuple(query, query.attr("request"), query.attr("result"));
    request_ = &extract_ref<coal::DistanceRequest>(keep_[1], "query.request");
    result_ = &extract_ref<coal::DistanceResult>(keep_[2], "query.result");
    const auto& tool = extract_ref<coal::CollisionGeometry>(query.attr("point"), "query.point");
    const bp::object shapes = query.attr("shapes"), transforms = query.attr("transforms");
    const Py_ssize_t n = bp::len(shapes);
    if (bp::len(transforms) != n)
      raise(PyExc_ValueError, "shapes and transforms must have the same length");
    for (Py_ssize_t i = 0; i < n; ++i) {
      const auto& shape = extract_ref<coal::CollisionGeometry>(shapes[i], "query.shapes[i]");
      pairs_.emplace_back(&tool, &shape);
      transforms_.push_back(
          &extract_ref<coal::Transform3s>(transforms[i], "query.transforms[i]"));
    }
    Array s(query.attr("sign"), "query.sign", 'd', n, false);
    Array eta(spec.attr("influence"), "influence", 'd', n, false);
    sign_.assign(s.f(), s.f() + n);
    influence_.assign(eta.f(), eta.f() + n);
    Array c(query.attr("centers"), "query.centers", 'd', -1, false);
    if (c.size() % 3 != 0 || c.size() / 3 > n)
      raise(PyExc_ValueError, "centers must have shape (m, 3) with m <= the obstacles");
    for (Py_ssize_t i = 0; i < c.size() / 3; ++i)
      centers_.emplace_back(c.f()[3 * i], c.f()[3 * i + 1], c.f()[3 * i + 2]);
    gradient_.resize(n);
  }

  std::size_t n_rows() const override { return pairs_.size(); }

  bool evaluate(const Eigen::Ref<const Eigen::VectorXd>& q, Point& pt) override {
    if (!kinematics_.compute(q, pt)) return false;
    point_tf_.setTranslation(pt.position);
    pt.minimum = kInf;
    for (std::size_t i = 0; i < pairs_.size(); ++i) {
      double d = pairs_[i](point_tf_, *transforms_[i], *request_, *result_);
      Eigen::Vector3d grad = result_->normal;
      if (i < centers_.size() && pt.position == centers_[i]) grad.setZero();
      d *= sign_[i];
      grad *= -sign_[i];
      const double h = d - margin_;
      if (!usable(h)) return false;
      pt.distance[static_cast<Py_ssize_t>(i)] = h;
      gradient_[i] = grad;
      pt.minimum = std::min(pt.minimum, d);
    }
    double rep_value = 0.0;
    Eigen::Vector3d rep = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < pairs_.size(); ++i) {
      const double d = pt.distance[static_cast<Py_ssize_t>(i)];
      if (!(d < influence_[i])) continue;
      const double gap = 1.0 / d - 1.0 / influence_[i];
      rep_value += gap * gap;
      rep -= (gap / (d * d)) * gradient_[i];
    }
    pt.value = pt.attractive + weight_ * (0.5 * rep_value);
    if (kinematics_.task_space_goal()) {
      const Eigen::Vector3d total = pt.attractive_gradient + weight_ * rep;
      pt.gradient.noalias() = pt.jacobian.transpose() * total;
    } else {
      const Eigen::Vector3d weighted = weight_ * rep;
      pt.gradient = pt.attractive_joint;
      pt.gradient.noalias() += pt.jacobian.transpose() * weighted;
    }
    if (rows_)
      for (std::size_t i = 0; i < pairs_.size(); ++i)
        pt.barrier.row(static_cast<Py_ssize_t>(i)).noalias() =
            (pt.jacobian.transpose() * gradient_[i]).transpose();
    return true;
  }

 private:
  bool rows_;
  bp::tuple keep_;  // the Python objects whose C++ objects this field uses
  const coal::DistanceRequest* request_ = nullptr;
  coal::DistanceResult* result_ = nullptr;
  coal::Transform3s point_tf_;
  std::vector<coal::ComputeDistance> pairs_;
  std::vector<const coal::Transform3s*> transforms_;
  std::vector<double> sign_, influence_;
  std::vector<Eigen::Vector3d> centers_;
  std::vector<Eigen::Vector3d> gradient_;
};

// Every collision body against every obstacle: the rows of a robots.BodyScene, the joint-space
// repulsion of planners.potentials.barrier_potential, rows active inside their influence.
class BodyField : public Field {
 public:
  // spec: a planners.compiled.FieldSpec with scene (a robots.BodyScene) and influence.
  explicit BodyField(const bp::object& spec) : Field(spec), rows_(spec.attr("scene")) {
    const auto n = static_cast<Py_ssize_t>(rows_.n_rows());
    Array eta(spec.attr("influence"), "influence", 'd', n, false);
    influence_.assign(eta.f(), eta.f() + n);
    // A row beyond its influence by the margin is inactive whatever its distance: its pair
    // is not given to coal when its bounding volumes are that far apart (BodyRows::compute).
    for (const double eta_i : influence_) cutoff_.push_back(eta_i + margin_);
    p1_.resize(3 * n);
    p2_.resize(3 * n);
    normal_.resize(3 * n);
    repulsion_.resize(nv());
  }

  std::size_t n_rows() const override { return rows_.n_rows(); }

  bool evaluate(const Eigen::Ref<const Eigen::VectorXd>& q, Point& pt) override {
    if (!kinematics_.compute(q, pt)) return false;
    const std::size_t n = rows_.n_rows();
    rows_.compute(pt.distance.data(), p1_.data(), p2_.data(), normal_.data(), pt.barrier.data(),
                  cutoff_.data());
    pt.minimum = kInf;
    for (std::size_t i = 0; i < n; ++i) {
      const double d = pt.distance[static_cast<Py_ssize_t>(i)];
      const double h = d - margin_;
      if (!usable(h)) return false;
      pt.minimum = std::min(pt.minimum, d);
      pt.distance[static_cast<Py_ssize_t>(i)] = h;
    }
    double rep_value = 0.0;
    repulsion_.setZero();
    for (std::size_t i = 0; i < n; ++i) {
      const auto r = static_cast<Py_ssize_t>(i);
      const double d = pt.distance[r];
      pt.active[i] = d < influence_[i];
      if (!pt.active[i]) continue;
      const double gap = 1.0 / d - 1.0 / influence_[i];
      rep_value += gap * gap;
      repulsion_.noalias() -= (gap / (d * d)) * pt.barrier.row(r).transpose();
    }
    pt.value = pt.attractive + weight_ * (0.5 * rep_value);
    pt.gradient = pt.attractive_joint;
    pt.gradient += weight_ * repulsion_;
    return true;
  }

 private:
  BodyRows rows_;
  std::vector<double> influence_, cutoff_, p1_, p2_, normal_;
  Eigen::VectorXd repulsion_;
};

std::unique_ptr<Field> make_field(const bp::object& spec, bool rows) {
  const std::string kind = get<std::string>(spec, "kind");
  if (kind == "tool") return std::make_unique<ToolField>(spec, rows);
  if (kind == "body") return std::make_unique<BodyField>(spec);
  raise(PyExc_ValueError, "spec.kind must be 'tool' or 'body', got '" + kind + "'");
}

// The path arrays of a planners.compiled.PathBuffer, written row by row.
struct PathArrays {
  PathArrays(const bp::object& q, const bp::object& buffer, Py_ssize_t nq, int task_dim,
             int nb_steps)
      : q(q, "q", 'd', nq, true),
        path(buffer.attr("path"), "path", 'd', -1, true),
        tool(buffer.attr("tool_path"), "tool_path", 'd', -1, true),
        values(buffer.attr("potential"), "potential", 'd', -1, true),
        clearance(buffer.attr("clearance"), "clearance", 'd', -1, true),
        slack(buffer.attr("slack"), "slack", 'd', -1, true),
        best(buffer.attr("best_error"), "best_error", 'd', -1, true) {
    if (nb_steps > this->values.size() || nb_steps > this->clearance.size() ||
        nb_steps > this->slack.size() || nb_steps > this->best.size() ||
        this->path.size() < nb_steps * nq || this->tool.size() < nb_steps * task_dim)
      raise(PyExc_ValueError, "the path arrays must hold nb_steps points");
  }
  Array q, path, tool, values, clearance, slack, best;
};

// Where a loop stopped: the first point left to the Python loop and, when a stopping rule on
// the control itself stopped the loop, the control computed there.
struct Advance {
  int step = 0;
  bp::object velocity;  // None, or the velocity as a list
  bp::object slack;     // None, or the CLF slack
};

// The step rule of planners.descent.descend: q + epsilon v, clipped to the joint limits when
// clip_lower / clip_upper are given (the gradient planner on spatial arms), and the stopping
// rules read before the control: the goal reached, no progress (planners.no_progress).
struct StepRule {
  explicit StepRule(const bp::object& spec, Py_ssize_t nv)
      : epsilon(get<double>(spec, "epsilon")),
        tolerance(get<double>(spec, "tolerance")),
        stop_at_goal(get<bool>(spec, "stop_at_goal")),
        goal_tolerance(get<double>(spec, "goal_tolerance")),
        orientation_tolerance(get<double>(spec, "orientation_tolerance")),
        joint_tolerance(get<double>(spec, "joint_tolerance")),
        progress_ratio(get<double>(spec, "progress_ratio")),
        progress_floor(get<double>(spec, "progress_floor")) {
    const bp::object window = spec.attr("progress_window");
    progress_window = window.is_none() ? 0 : bp::extract<int>(window)();
    if (progress_window < 0 || (!window.is_none() && progress_window == 0))
      raise(PyExc_ValueError, "progress_window must be None or an integer >= 1");
    if (!(progress_ratio > 0.0 && progress_ratio < 1.0))
      raise(PyExc_ValueError, "progress_ratio must be a number in (0, 1)");
    if (!(std::isfinite(progress_floor) && progress_floor >= 0.0))
      raise(PyExc_ValueError, "progress_floor must be a finite number >= 0");
    const bp::object lo = spec.attr("clip_lower"), up = spec.attr("clip_upper");
    if (lo.is_none() != up.is_none())
      raise(PyExc_ValueError, "clip_lower and clip_upper go together");
    clip = !lo.is_none();
    if (clip) {
      Array l(lo, "clip_lower", 'd', nv, false), u(up, "clip_upper", 'd', nv, false);
      lower = Eigen::Map<const Eigen::VectorXd>(l.f(), nv);
      upper = Eigen::Map<const Eigen::VectorXd>(u.f(), nv);
    }
  }
  // Whether the goal is within its tolerances (planners.descent: goals.GoalTolerance.reached).
  bool at_goal(const GoalErrors& e) const {
    return !(e.position > goal_tolerance || e.orientation > orientation_tolerance ||
             e.joint > joint_tolerance);
  }
  // Whether the no-progress rule stops the plan at point k, whose best goal error is
  // best_k; best holds b_0 ... b_{k-1} (planners.no_progress.no_progress).
  bool no_progress(const double* best, int k, double best_k) const {
    return progress_window > 0 && k >= progress_window && best_k > progress_floor &&
           best_k > (1.0 - progress_ratio) * best[k - progress_window];
  }

  double epsilon, tolerance;
  bool stop_at_goal;
  double goal_tolerance, orientation_tolerance, joint_tolerance;
  double progress_ratio, progress_floor;  // progress_floor [error units]: the rule rests below
  int progress_window = 0;                 // 0 for no rule
  bool clip = false;
  Eigen::VectorXd lower, upper;
};

// The descent loop of planners/descent.py over a field: steps from point k while no stopping
// rule can apply. control(pt, q, v, slack) computes the velocity at pt, or returns false to
// stop (the Python loop then computes it and says why).
template <class ControlFn>
Advance descend(Field& field, Point& pt, ControlFn&& control, const StepRule& rule, int k,
                int nb_steps, const bp::object& seconds, const bp::object& cancel,
                PathArrays& out) {
  const Py_ssize_t nq = field.nv();
  const int dim = field.task_dim();
  if (k < 0) raise(PyExc_ValueError, "k must be >= 0");
  const Clock::time_point deadline = deadline_after(seconds);
  const CancelCheck cancelled(cancel);
  Eigen::Map<Eigen::VectorXd> q(out.q.f(), nq);
  Eigen::VectorXd v(nq), next(nq);
  bool computed = false;
  double slack = kNaN;
  {
    NoGil released;
    for (; k < nb_steps; ++k) {
      if (!field.evaluate(q, pt)) break;
      if (Clock::now() > deadline || cancelled.requested()) break;
      if (rule.stop_at_goal && rule.at_goal(pt.errors)) break;
      // b_k = min(b_{k-1}, e_k), as planners.no_progress.running_best
      const double error = field.goal_error(pt);
      const double best = k == 0 || error < out.best.f()[k - 1] ? error : out.best.f()[k - 1];
      if (rule.no_progress(out.best.f(), k, best)) break;
      slack = kNaN;
      if (!control(pt, q, v, slack)) break;
      computed = true;
      double squared = v.squaredNorm();
      if (!std::isfinite(squared)) break;
      next = q + rule.epsilon * v;
      if (rule.clip) {
        next = next.cwiseMax(rule.lower).cwiseMin(rule.upper);
        squared = ((next - q) / rule.epsilon).squaredNorm();
      }
      if (std::sqrt(squared) < rule.tolerance || k == nb_steps - 1) break;
      computed = false;
      double* row = out.path.f() + static_cast<Py_ssize_t>(k) * nq;
      for (Py_ssize_t j = 0; j < nq; ++j) row[j] = q[j];
      for (int j = 0; j < dim; ++j) out.tool.f()[k * dim + j] = pt.position[j];
      out.values.f()[k] = pt.value;
      out.clearance.f()[k] = pt.minimum;
      out.slack.f()[k] = slack;
      out.best.f()[k] = best;
      q = next;
    }
  }
  Advance stop;
  stop.step = k;
  if (computed) {
    bp::list velocity;
    for (Py_ssize_t j = 0; j < nq; ++j) velocity.append(v[j]);
    stop.velocity = velocity;
    if (!std::isnan(slack)) stop.slack = bp::object(slack);
  }
  return stop;
}

// The gradient planner's steps: v = -dU/dq.
class GradientLoop {
 public:
  GradientLoop(const bp::object& field, const bp::object& rule)
      : field_(make_field(field, false)), rule_(rule, field_->nv()), pt_(field_->point()) {}

  Advance advance(const bp::object& q, int k, int nb_steps, const bp::object& seconds,
                  const bp::object& buffer, const bp::object& cancel) {
    PathArrays out(q, buffer, field_->nv(), field_->task_dim(), nb_steps);
    auto control = [](const Point& pt, const Eigen::Ref<const Eigen::VectorXd>&,
                      Eigen::VectorXd& v, double&) {
      v = -pt.gradient;
      return true;
    };
    return descend(*field_, pt_, control, rule_, k, nb_steps, seconds, cancel, out);
  }

 private:
  std::unique_ptr<Field> field_;
  StepRule rule_;
  Point pt_;
};

// One block of the QP's rows, as a planners.qp.QpBlock describes it.
struct Block {
  enum Kind { kClf, kBarrier, kJointLimits, kVelocity } kind;
  std::size_t offset, count;
  bool selects = false;  // barrier: picks its rows among more protected rows (planners.qp)
  double rate = 0.0;
  Eigen::VectorXd lower, upper;  // joint limits, or -bound and bound
};

// The CLF-CBF planner's steps: the QP of a planners.qp.QpLayout filled at each point and
// solved with the plan's one OSQP problem.
class ClfCbfLoop {
 public:
  // field, rule: as GradientLoop's; layout: a planners.qp.QpLayout; pattern: its QpPattern;
  // scheme: a planners.osqp_backend.SolveScheme.
  ClfCbfLoop(const bp::object& field, const bp::object& rule, const bp::object& layout,
             const bp::object& pattern, const bp::object& scheme)
      : field_(make_field(field, true)),
        rule_(rule, field_->nv()),
        pt_(field_->point()),
        qp_(pattern, scheme) {
    const Py_ssize_t nv = field_->nv();
    if (get<Py_ssize_t>(layout, "nv") != nv || qp_.cols() != nv + 1)
      raise(PyExc_ValueError, "the layout's nv is not the robot's");
    buffer_ = get<double>(field, "barrier_buffer");
    if (!(std::isfinite(buffer_) && buffer_ >= 0.0))
      raise(PyExc_ValueError, "barrier_buffer must be a finite number >= 0");
    rows_ = static_cast<std::size_t>(qp_.rows());
    position_.assign(rows_ * static_cast<std::size_t>(nv + 1), -1);
    for (std::size_t r = 0; r < rows_; ++r)
      for (Py_ssize_t c = 0; c <= nv; ++c)
        position_[static_cast<std::size_t>(c) * rows_ + r] =
            qp_.position(static_cast<OSQPInt>(r), static_cast<OSQPInt>(c));
    const bp::object blocks = layout.attr("blocks"), offsets = layout.attr("offsets");
    for (Py_ssize_t b = 0; b < bp::len(blocks); ++b) {
      const bp::object obj = blocks[b];
      const std::string kind = get<std::string>(obj, "kind");
      Block block{};
      block.offset = bp::extract<std::size_t>(offsets[b])();
      block.count = bp::extract<std::size_t>(offsets[b + 1])() - block.offset;
      if (kind == "clf") {
        block.kind = Block::kClf;
        block.rate = get<double>(obj, "rate");
      } else if (kind == "barrier") {
        block.kind = Block::kBarrier;
        block.rate = get<double>(obj, "rate");
        const std::size_t count = get<std::size_t>(obj, "count");
        block.selects = get<bool>(obj, "selects");
        if (count != field_->n_rows() || (block.selects ? block.count > count : block.count != count))
          raise(PyExc_ValueError, "the barrier block's rows are not the field's");
      } else if (kind == "joint_limits" || kind == "velocity") {
        const bool limits = kind == "joint_limits";
        block.kind = limits ? Block::kJointLimits : Block::kVelocity;
        Array a(obj.attr(limits ? "lower" : "bound"), limits ? "lower" : "bound", 'd', nv, false);
        block.lower = Eigen::Map<const Eigen::VectorXd>(a.f(), nv);
        if (limits) {
          Array u(obj.attr("upper"), "upper", 'd', nv, false);
          block.upper = Eigen::Map<const Eigen::VectorXd>(u.f(), nv);
          block.rate = get<double>(obj, "rate");
        } else {
          block.upper = block.lower;
          block.lower = -block.upper;
        }
      } else {
        raise(PyExc_ValueError, "the compiled loop has no block '" + kind + "'");
      }
      blocks_.push_back(block);
    }
    if (blocks_.empty() || blocks_.back().offset + blocks_.back().count != rows_)
      raise(PyExc_ValueError, "the layout's blocks do not cover the QP's rows");
    a_.assign(qp_.nnz(), 0.0);
    lower_.assign(rows_, 0.0);
    upper_.assign(rows_, 0.0);
    try {
      for (const Block& block : blocks_) constant(block);
      Point probe = field_->point();
      probe.jacobian.setZero();
      probe.attractive_gradient.setZero();
      probe.attractive_joint.setZero();
      probe.barrier.setZero();
      probe.distance.setOnes();
      fill(probe, Eigen::VectorXd::Zero(nv));  // every entry a step writes lies in the pattern
    } catch (const std::out_of_range&) {
      raise(PyExc_ValueError, "the layout's pattern lacks entries its blocks write");
    }
  }

  Advance advance(const bp::object& q, int k, int nb_steps, const bp::object& seconds,
                  const bp::object& buffer, const bp::object& cancel) {
    PathArrays out(q, buffer, field_->nv(), field_->task_dim(), nb_steps);
    auto control = [this](const Point& pt, const Eigen::Ref<const Eigen::VectorXd>& qk,
                          Eigen::VectorXd& v, double& delta) { return step(pt, qk, v, delta); };
    return descend(*field_, pt_, control, rule_, k, nb_steps, seconds, cancel, out);
  }

  // The safety filter at q (planners/safety_filter.py): this loop's rows, from a layout
  // without the CLF block, for the reference ref. Solved in the shifted variable w = u - ref
  // (bounds moved by A ref); ref itself is the answer when it keeps every row. out: arrays
  // qdot (nv), h (the field's rows: d - margin), held (the barrier block's rows: the
  // protected row each holds, -1 for none), values (A qdot), lower and upper (the rows'
  // bounds), a_data (A's stored entries). Returns (code, iterations, status): code 0 the reference kept, 1 modified,
  // 2 no QP solution (qdot = 0), 3 not evaluated (a non-finite configuration or distance).
  bp::tuple filter(const bp::object& q_obj, const bp::object& ref_obj, const bp::object& out) {
    const Py_ssize_t nv = field_->nv();
    const auto n = static_cast<Py_ssize_t>(field_->n_rows());
    const auto rows = static_cast<Py_ssize_t>(rows_);
    Array q(q_obj, "q", 'd', nv, false), ref(ref_obj, "ref", 'd', nv, false);
    Array qdot(out.attr("qdot"), "qdot", 'd', nv, true), h(out.attr("h"), "h", 'd', n, true);
    Array held(out.attr("held"), "held", 'i', -1, true);
    Array values(out.attr("values"), "values", 'd', rows, true);
    Array lower(out.attr("lower"), "lower", 'd', rows, true);
    Array upper(out.attr("upper"), "upper", 'd', rows, true);
    Array a_data(out.attr("a_data"), "a_data", 'd', static_cast<Py_ssize_t>(a_.size()), true);
    const Eigen::Map<const Eigen::VectorXd> qv(q.f(), nv), rv(ref.f(), nv);
    field_->set_strict(false);
    const bool evaluated = field_->evaluate(qv, pt_);
    field_->set_strict(true);
    if (!evaluated) return bp::make_tuple(3, 0, std::string("non-finite configuration or rows"));
    fill(pt_, qv);
    std::copy(pt_.distance.data(), pt_.distance.data() + n, h.f());
    std::copy(lower_.begin(), lower_.end(), lower.f());
    std::copy(upper_.begin(), upper_.end(), upper.f());
    std::copy(a_.begin(), a_.end(), a_data.f());
    for (const Block& block : blocks_) {
      if (block.kind != Block::kBarrier) continue;
      if (held.size() != static_cast<Py_ssize_t>(block.count))
        raise(PyExc_ValueError, "held must have one value per barrier row of the QP");
      for (std::size_t i = 0; i < block.count; ++i) {
        const bool used = !block.selects || i < picked_.size();
        held.i()[i] = used ? static_cast<long long>(block.selects ? picked_[i] : i) : -1;
      }
    }
    times(rv.data(), values.f());
    bool keeps = true;
    for (Py_ssize_t r = 0; r < rows && keeps; ++r)
      keeps = lower_[r] <= values.f()[r] && values.f()[r] <= upper_[r];
    if (keeps) {
      std::copy(rv.data(), rv.data() + nv, qdot.f());
      return bp::make_tuple(0, 0, std::string("kept"));
    }
    shifted_lower_.resize(rows_);
    shifted_upper_.resize(rows_);
    for (std::size_t r = 0; r < rows_; ++r) {
      shifted_lower_[r] = lower_[r] - values.f()[r];
      shifted_upper_[r] = upper_[r] - values.f()[r];
    }
    const QpOutcome outcome = qp_.solve(a_.data(), shifted_lower_.data(), shifted_upper_.data());
    if (!outcome.found) {
      std::fill(qdot.f(), qdot.f() + nv, 0.0);
      return bp::make_tuple(2, outcome.iterations, outcome.status);
    }
    for (Py_ssize_t j = 0; j < nv; ++j) qdot.f()[j] = rv[j] + qp_.x()[j];
    times(qdot.f(), values.f());
    return bp::make_tuple(1, outcome.iterations, outcome.status);
  }

 private:
  // out = A u over the velocities (the slack column left out), (rows,).
  void times(const double* u, double* out) const {
    const Py_ssize_t nv = field_->nv();
    std::fill(out, out + rows_, 0.0);
    for (Py_ssize_t c = 0; c < nv; ++c)
      for (std::size_t r = 0; r < rows_; ++r) {
        const std::ptrdiff_t k = position_[static_cast<std::size_t>(c) * rows_ + r];
        if (k >= 0) out[r] += a_[static_cast<std::size_t>(k)] * u[c];
      }
  }

  // Entry (row, col) of A among the pattern's stored entries (planners.qp: each block's
  // structure); refused when the pattern lacks it.
  double& entry(std::size_t row, Py_ssize_t col) {
    const std::ptrdiff_t k = position_[static_cast<std::size_t>(col) * rows_ + row];
    if (k < 0) throw std::out_of_range("entry outside the QP's pattern");
    return a_[static_cast<std::size_t>(k)];
  }

  // The entries that never change (planners.qp: each block's compute_constant).
  void constant(const Block& block) {
    const Py_ssize_t nv = field_->nv();
    switch (block.kind) {
      case Block::kClf:
        entry(block.offset, nv) = -1.0;
        lower_[block.offset] = -kInf;
        break;
      case Block::kBarrier:
        for (std::size_t i = 0; i < block.count; ++i) upper_[block.offset + i] = kInf;
        break;
      case Block::kVelocity:
        for (Py_ssize_t j = 0; j < nv; ++j) {
          lower_[block.offset + j] = block.lower[j];
          upper_[block.offset + j] = block.upper[j];
        }
        [[fallthrough]];
      case Block::kJointLimits:
        for (Py_ssize_t j = 0; j < nv; ++j) entry(block.offset + j, j) = 1.0;
        break;
    }
  }

  // This step's QP, then the solve.
  bool step(const Point& pt, const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::VectorXd& v,
            double& delta) {
    fill(pt, q);
    const QpOutcome outcome = qp_.solve(a_.data(), lower_.data(), upper_.data());
    if (!outcome.found) return false;
    const double* x = qp_.x();
    const Py_ssize_t nv = field_->nv();
    for (Py_ssize_t j = 0; j < nv; ++j) v[j] = x[j];
    delta = x[nv];
    return true;
  }

  // The rows a barrier block of `slots` rows enforces (planners.qp.enforced_rows): every active
  // row if they fit, else the `slots` active rows of smallest value (ties by index), in order.
  void select(const Point& pt, std::size_t slots) {
    picked_.clear();
    for (std::size_t i = 0; i < pt.active.size(); ++i)
      if (pt.active[i]) picked_.push_back(i);
    if (picked_.size() <= slots) return;
    auto closer = [&pt](std::size_t a, std::size_t b) {
      const double ha = pt.distance[static_cast<Py_ssize_t>(a)];
      const double hb = pt.distance[static_cast<Py_ssize_t>(b)];
      return ha < hb || (ha == hb && a < b);
    };
    std::nth_element(picked_.begin(), picked_.begin() + static_cast<std::ptrdiff_t>(slots),
                     picked_.end(), closer);
    picked_.resize(slots);
    std::sort(picked_.begin(), picked_.end());
  }

  // This step's entries and bounds (planners.qp: each block's compute_rows).
  void fill(const Point& pt, const Eigen::Ref<const Eigen::VectorXd>& q) {
    const Py_ssize_t nv = field_->nv();
    for (const Block& block : blocks_) {
      const std::size_t o = block.offset;
      switch (block.kind) {
        case Block::kClf:
          for (Py_ssize_t j = 0; j < nv; ++j) entry(o, j) = pt.attractive_joint[j];
          upper_[o] = -block.rate * pt.attractive;
          break;
        case Block::kBarrier:
          if (block.selects) {
            select(pt, block.count);
            for (std::size_t i = 0; i < block.count; ++i) {
              const bool used = i < picked_.size();
              const auto r = used ? static_cast<Py_ssize_t>(picked_[i]) : 0;
              for (Py_ssize_t j = 0; j < nv; ++j) entry(o + i, j) = used ? pt.barrier(r, j) : 0.0;
              lower_[o + i] = used ? (pt.distance[r] - buffer_) * -block.rate : -kInf;
            }
            break;
          }
          for (std::size_t i = 0; i < block.count; ++i) {
            const auto r = static_cast<Py_ssize_t>(i);
            for (Py_ssize_t j = 0; j < nv; ++j) entry(o + i, j) = pt.barrier(r, j);
            lower_[o + i] = pt.active[i] ? (pt.distance[r] - buffer_) * -block.rate : -kInf;
          }
          break;
        case Block::kJointLimits:
          for (Py_ssize_t j = 0; j < nv; ++j) {
            lower_[o + j] = (q[j] - block.lower[j]) * -block.rate;
            upper_[o + j] = (block.upper[j] - q[j]) * block.rate;
          }
          break;
        case Block::kVelocity:
          break;
      }
    }
  }

  std::unique_ptr<Field> field_;
  StepRule rule_;
  Point pt_;
  OsqpQp qp_;
  std::size_t rows_ = 0;
  std::vector<Block> blocks_;
  std::vector<double> a_, lower_, upper_;
  std::vector<std::ptrdiff_t> position_;  // (row, col) -> stored entry, column-major
  std::vector<std::size_t> picked_;       // the protected rows a selecting barrier block holds
  std::vector<double> shifted_lower_, shifted_upper_;  // the filter's bounds on w = u - ref
  double buffer_ = 0.0;                   // [m]: the barrier rows aim this far beyond the margin
};

// OsqpQp for the Python loop: solve(a, lower, upper, x) writes the solution into x when found.
QpOutcome solve_qp(OsqpQp& qp, const bp::object& a_obj, const bp::object& lower_obj,
                   const bp::object& upper_obj, const bp::object& x_obj) {
  const auto rows = static_cast<Py_ssize_t>(qp.rows());
  Array a(a_obj, "a_data", 'd', static_cast<Py_ssize_t>(qp.nnz()), false);
  Array lower(lower_obj, "lower", 'd', rows, false), upper(upper_obj, "upper", 'd', rows, false);
  Array x(x_obj, "x", 'd', qp.cols(), true);
  QpOutcome out = qp.solve(a.f(), lower.f(), upper.f());
  if (out.found) std::copy(qp.x(), qp.x() + qp.cols(), x.f());
  return out;
}

// How each cell of sweep_point_spheres stopped, in the order the loop checks its rules.
enum Stop : long long {
  kRunning = 0,
  kNonFinitePoint = 1,
  kCollision = 2,
  kNonFiniteControl = 3,
  kConverged = 4,
  kStalled = 5,
  kMaxSteps = 6,
  kTimedOut = 7,
};

// Every cell of a point-robot sweep among spheres at once (see planners/sweep.py). spheres:
// centers (s, 2), radius, sign, influence (s,); cells: x (m, 2, overwritten with the final
// points), goal (m, 2), alpha, epsilon, conic (m,); rule: nb_steps, tolerance,
// goal_tolerance; out: stop (m, int64, a Stop), steps (m, int64), min_clearance (m,).
void sweep_point_spheres(const bp::object& spheres, const bp::object& cells,
                         const bp::object& rule, const bp::object& seconds,
                         const bp::object& out) {
  Array radius(spheres.attr("radius"), "radius", 'd', -1, false);
  const Py_ssize_t ns = radius.size();
  Array centers(spheres.attr("centers"), "centers", 'd', 2 * ns, false);
  Array sign(spheres.attr("sign"), "sign", 'd', ns, false);
  Array eta(spheres.attr("influence"), "influence", 'd', ns, false);
  Array alpha(cells.attr("alpha"), "alpha", 'd', -1, false);
  const Py_ssize_t m = alpha.size();
  Array x(cells.attr("x"), "x", 'd', 2 * m, true), goal(cells.attr("goal"), "goal", 'd', 2 * m, false);
  Array eps(cells.attr("epsilon"), "epsilon", 'd', m, false);
  Array conic(cells.attr("conic"), "conic", 'd', m, false);
  Array code(out.attr("stop"), "stop", 'i', m, true), steps(out.attr("steps"), "steps", 'i', m, true);
  Array clear(out.attr("min_clearance"), "min_clearance", 'd', m, true);
  const int nb_steps = get<int>(rule, "nb_steps");
  const double tolerance = get<double>(rule, "tolerance");
  const double goal_tolerance = get<double>(rule, "goal_tolerance");
  const Clock::time_point deadline = deadline_after(seconds);
  NoGil released;
  std::vector<Py_ssize_t> live(m);
  for (Py_ssize_t i = 0; i < m; ++i) live[i] = i;
  std::vector<double> d(ns), gx(ns), gy(ns), inv_eta(ns);
  for (Py_ssize_t s = 0; s < ns; ++s) inv_eta[s] = 1.0 / eta.f()[s];
  const double* c = centers.f();
  for (int k = 0; k < nb_steps && !live.empty(); ++k) {
    const bool late = Clock::now() > deadline;
    std::size_t kept = 0;
    for (const Py_ssize_t i : live) {
      double* xi = x.f() + 2 * i;
      double clr = kInf;
      bool nan = false, touching = false;
      for (Py_ssize_t s = 0; s < ns; ++s) {
        const double ox = xi[0] - c[2 * s], oy = xi[1] - c[2 * s + 1];
        const double norm = std::sqrt(ox * ox + oy * oy);
        d[s] = sign.f()[s] * (norm - radius.f()[s]);
        nan = nan || std::isnan(d[s]);
        clr = std::min(clr, d[s]);
        touching = touching || d[s] <= 0.0;
        // the same operations, in the same order, as the one-at-a-time plans' distances
        gx[s] = (norm > 0.0 ? ox / norm : 0.0) * sign.f()[s];
        gy[s] = (norm > 0.0 ? oy / norm : 0.0) * sign.f()[s];
      }
      if (nan) clr = kNaN;
      clear.f()[i] = k ? std::fmin(clear.f()[i], clr) : clr;
      if (late) {
        code.i()[i] = kTimedOut;
        steps.i()[i] = k;
        continue;
      }
      double rx = 0.0, ry = 0.0;
      for (Py_ssize_t s = 0; s < ns; ++s) {
        if (!(d[s] < eta.f()[s])) continue;
        const double coef = (1.0 / d[s] - inv_eta[s]) / (d[s] * d[s]);
        rx += coef * gx[s];
        ry += coef * gy[s];
      }
      rx = touching ? kNaN : -rx;
      ry = touching ? kNaN : -ry;
      const double* gi = goal.f() + 2 * i;
      const double ex = xi[0] - gi[0], ey = xi[1] - gi[1];
      const double dist = std::sqrt(ex * ex + ey * ey);
      double ax, ay;
      if (conic.f()[i] != 0.0) {
        ax = dist > 0.0 ? ex / dist : 0.0;
        ay = dist > 0.0 ? ey / dist : 0.0;
      } else {
        ax = 2.0 * ex;
        ay = 2.0 * ey;
      }
      const double vx = -(ax + alpha.f()[i] * rx), vy = -(ay + alpha.f()[i] * ry);
      const double vnorm = std::sqrt(vx * vx + vy * vy);
      const bool small = vnorm < tolerance;
      Stop found = kRunning;
      if (!(std::isfinite(xi[0]) && std::isfinite(xi[1])))
        found = kNonFinitePoint;
      else if (clr < 0.0)
        found = kCollision;
      else if (!(std::isfinite(vx) && std::isfinite(vy)))
        found = kNonFiniteControl;
      else if (small && dist <= goal_tolerance)
        found = kConverged;
      else if (small)
        found = kStalled;
      else if (k == nb_steps - 1)
        found = kMaxSteps;
      if (found != kRunning) {
        code.i()[i] = found;
        steps.i()[i] = k;
        continue;
      }
      xi[0] += eps.f()[i] * vx;
      xi[1] += eps.f()[i] * vy;
      live[kept++] = i;
    }
    live.resize(kept);
    if (late) break;
  }
}

}  // namespace

BOOST_PYTHON_MODULE(_native) {
  bp::class_<Advance>("Advance", "Where a compiled loop stopped.", bp::no_init)
      .def_readonly("step", &Advance::step)
      .def_readonly("velocity", &Advance::velocity)
      .def_readonly("slack", &Advance::slack);
  bp::class_<GradientLoop, boost::noncopyable>(
      "GradientLoop", "The gradient planner's steps over a field.",
      bp::init<bp::object, bp::object>(bp::args("self", "field", "rule")))
      .def("advance", &GradientLoop::advance,
           bp::args("self", "q", "k", "nb_steps", "seconds", "buffer", "cancel"),
           "Step while no stopping rule can apply; returns where it stopped.");
  bp::class_<ClfCbfLoop, boost::noncopyable>(
      "ClfCbfLoop", "The CLF-CBF planner's steps over a field, one OSQP problem.",
      bp::init<bp::object, bp::object, bp::object, bp::object, bp::object>(
          bp::args("self", "field", "rule", "layout", "pattern", "scheme")))
      .def("advance", &ClfCbfLoop::advance,
           bp::args("self", "q", "k", "nb_steps", "seconds", "buffer", "cancel"),
           "Step while no stopping rule can apply; returns where it stopped.")
      .def("filter", &ClfCbfLoop::filter, bp::args("self", "q", "ref", "out"),
           "The safety filter at q for the reference ref; returns (code, iterations, status).");
  bp::class_<QpOutcome>("QpOutcome", "How one QP solve ended.", bp::no_init)
      .def_readonly("found", &QpOutcome::found)
      .def_readonly("exact", &QpOutcome::exact)
      .def_readonly("invalid", &QpOutcome::invalid)
      .def_readonly("iterations", &QpOutcome::iterations)
      .add_property("status", +[](const QpOutcome& out) { return out.status; });
  bp::class_<OsqpQp, boost::noncopyable>(
      "OsqpQp", "One OSQP problem of a fixed pattern, solved with the solve scheme.",
      bp::init<bp::object, bp::object>(bp::args("self", "pattern", "scheme")))
      .def("solve", &solve_qp, bp::args("self", "a_data", "lower", "upper", "x"),
           "Solve with these entries and bounds; the solution goes into x when found.");
  bp::enum_<Stop>("Stop", "How a sweep cell stopped, in the order the rules are checked.")
      .value("running", kRunning)
      .value("non_finite_point", kNonFinitePoint)
      .value("collision", kCollision)
      .value("non_finite_control", kNonFiniteControl)
      .value("converged", kConverged)
      .value("stalled", kStalled)
      .value("max_steps", kMaxSteps)
      .value("timed_out", kTimedOut);
  bp::def("sweep_point_spheres", &sweep_point_spheres,
          bp::args("spheres", "cells", "rule", "seconds", "out"),
          "Every cell of a point-robot sweep among spheres at once.");
}
