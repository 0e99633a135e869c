// planners._native: compiled step loops of the planners (wrapped by planners/compiled.py).
//
// ToolField evaluates a tool point among obstacles: the same Pinocchio kinematics as
// robots.Robot.kinematics, the same coal distance functors, request and result objects as
// planners.world.DistanceField (taken from Python, not rebuilt), and the same formulas as
// planners/potentials.py. ToolDescent (gradient) and ClfCbfToolLoop (CLF-CBF, with OSQP's C
// API from the library the osqp package loaded) run the descent loop of planners/descent.py
// over it. They stop at the first point where any stopping rule of the loop could apply and
// leave that point to the Python loop, which evaluates it and words the verdict.
//
// sweep_point_spheres runs the batched sweep of planners/sweep.py over every cell at once,
// with the closed-form distances of a point to spheres.
//
// The loops release the GIL while they step.

#include <Python.h>
#include <dlfcn.h>

#include <boost/python.hpp>

#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <coal/collision_data.h>
#include <coal/distance.h>
#include <coal/shape/geometric_shapes.h>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>

#include "armplan/support.hpp"
#include "osqp_api_types.h"

namespace bp = boost::python;

namespace {

using armplan_native::Array;
using armplan_native::extract_ref;
using armplan_native::raise;
using armplan_native::Data;
using armplan_native::Model;
using Clock = std::chrono::steady_clock;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

class NoGil {
 public:
  NoGil() : state_(PyEval_SaveThread()) {}
  NoGil(const NoGil&) = delete;
  NoGil& operator=(const NoGil&) = delete;
  ~NoGil() { PyEval_RestoreThread(state_); }

 private:
  PyThreadState* state_;
};

Clock::time_point deadline_after(double seconds) {
  if (!(seconds < 1e9)) return Clock::time_point::max();
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(
                            std::chrono::duration<double>(std::max(seconds, 0.0)));
}

// A tool point among obstacles: kinematics, distances and potentials at one configuration.
class ToolField {
 public:
  // Args (Python): model, data (pinocchio), frame_id, point (coal shape of the tool point),
  // shapes, transforms (coal, one per obstacle), sign (float64 (n,)), centers (float64 (m, 3),
  // the sphere centers, the first m obstacles), influence (float64 (n,)), request, result (coal),
  // goal (float64 (3,)), power (1 conic, 2 quadratic), weight (alpha), task_dim.
  ToolField(bp::object model, bp::object data, int frame_id, bp::object point, bp::list shapes,
            bp::list transforms, bp::object sign, bp::object centers, bp::object influence,
            bp::object request, bp::object result, bp::object goal, int power, double weight,
            int task_dim)
      : keep_(bp::make_tuple(model, data, point, shapes, transforms, request, result)),
        model_(extract_ref<Model>(model, "model")),
        data_(extract_ref<Data>(data, "data")),
        frame_id_(static_cast<pinocchio::FrameIndex>(frame_id)),
        request_(extract_ref<coal::DistanceRequest>(request, "request")),
        result_(extract_ref<coal::DistanceResult>(result, "result")),
        power_(power),
        weight_(weight),
        task_dim_(task_dim),
        jacobian6_(6, model_.nv) {
    if (frame_id < 0 || frame_id >= model_.nframes)
      raise(PyExc_ValueError, "frame_id is not a frame of the model");
    if (power != 1 && power != 2) raise(PyExc_ValueError, "power must be 1 or 2");
    if (task_dim < 1 || task_dim > 3) raise(PyExc_ValueError, "task_dim must be 1, 2 or 3");
    if (model_.nq != model_.nv) raise(PyExc_ValueError, "the model must have nq == nv");
    const auto& tool = extract_ref<coal::CollisionGeometry>(point, "point");
    const Py_ssize_t n = bp::len(shapes);
    if (bp::len(transforms) != n)
      raise(PyExc_ValueError, "shapes and transforms must have the same length");
    for (Py_ssize_t i = 0; i < n; ++i) {
      const auto& shape = extract_ref<coal::CollisionGeometry>(shapes[i], "shapes[i]");
      pairs_.emplace_back(&tool, &shape);
      transforms_.push_back(&extract_ref<coal::Transform3s>(transforms[i], "transforms[i]"));
    }
    Array s(sign, "sign", 'd', n, false), eta(influence, "influence", 'd', n, false);
    sign_.assign(s.f(), s.f() + n);
    influence_.assign(eta.f(), eta.f() + n);
    Array c(centers, "centers", 'd', -1, false);
    if (c.size() % 3 != 0 || c.size() / 3 > n)
      raise(PyExc_ValueError, "centers must have shape (m, 3) with m <= the obstacles");
    for (Py_ssize_t i = 0; i < c.size() / 3; ++i)
      centers_.emplace_back(c.f()[3 * i], c.f()[3 * i + 1], c.f()[3 * i + 2]);
    Array g(goal, "goal", 'd', 3, false);
    goal_ = Eigen::Vector3d(g.f()[0], g.f()[1], g.f()[2]);
    distance_.resize(n);
    gradient_.resize(n);
  }

  // Kinematics (as robots.Robot.kinematics), distances (as planners.world.DistanceField) and
  // potentials (as planners.potentials) at q. Returns false where the Python loop must look:
  // a non-finite configuration or tool position, or a distance that is not > 0.
  bool evaluate(const Eigen::Ref<const Eigen::VectorXd>& q) {
    pinocchio::computeJointJacobians(model_, data_, q);
    pinocchio::updateFramePlacements(model_, data_);
    jacobian6_.setZero();
    pinocchio::getFrameJacobian(model_, data_, frame_id_, pinocchio::LOCAL_WORLD_ALIGNED,
                                jacobian6_);
    position = data_.oMf[frame_id_].translation();
    jacobian = jacobian6_.topRows<3>();
    if (!q.allFinite() || !position.allFinite()) return false;
    point_tf_.setTranslation(position);
    minimum = kInf;
    for (std::size_t i = 0; i < pairs_.size(); ++i) {
      double d = pairs_[i](point_tf_, *transforms_[i], request_, result_);
      Eigen::Vector3d grad = result_.normal;
      if (i < centers_.size() && position == centers_[i]) grad.setZero();
      d *= sign_[i];
      grad *= -sign_[i];
      if (!(std::isfinite(d) && d > 0.0)) return false;
      distance_[i] = d;
      gradient_[i] = grad;
      minimum = std::min(minimum, d);
    }
    const Eigen::Vector3d e = position - goal_;
    const double dist = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    if (power_ == 2) {
      attractive = dist * dist;
      attractive_gradient = 2.0 * e;
    } else if (dist == 0.0) {
      attractive = 0.0;
      attractive_gradient.setZero();
    } else {
      attractive = dist;
      attractive_gradient = e / dist;
    }
    double rep_value = 0.0;
    Eigen::Vector3d rep = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < pairs_.size(); ++i) {
      const double d = distance_[i];
      if (!(d < influence_[i])) continue;
      const double gap = 1.0 / d - 1.0 / influence_[i];
      rep_value += gap * gap;
      rep -= (gap / (d * d)) * gradient_[i];
    }
    value = attractive + weight_ * (0.5 * rep_value);
    total_gradient = attractive_gradient + weight_ * rep;
    return true;
  }

  Py_ssize_t nv() const { return model_.nv; }
  int task_dim() const { return task_dim_; }
  std::size_t obstacles() const { return pairs_.size(); }
  const Eigen::Vector3d& distance_gradient(std::size_t i) const { return gradient_[i]; }
  double distance(std::size_t i) const { return distance_[i]; }

  // Results of the last evaluate().
  Eigen::Vector3d position;
  Eigen::Matrix<double, 3, Eigen::Dynamic> jacobian;
  double minimum = kInf;
  double attractive = 0.0, value = 0.0;
  Eigen::Vector3d attractive_gradient, total_gradient;

 private:
  bp::tuple keep_;  // the Python objects whose C++ objects this field uses
  const Model& model_;
  Data& data_;
  pinocchio::FrameIndex frame_id_;
  const coal::DistanceRequest& request_;
  coal::DistanceResult& result_;
  coal::Transform3s point_tf_;
  std::vector<coal::ComputeDistance> pairs_;
  std::vector<const coal::Transform3s*> transforms_;
  std::vector<double> sign_, influence_;
  std::vector<Eigen::Vector3d> centers_;
  Eigen::Vector3d goal_;
  int power_;
  double weight_;
  int task_dim_;
  pinocchio::Data::Matrix6x jacobian6_;
  std::vector<double> distance_;
  std::vector<Eigen::Vector3d> gradient_;
};

// The path arrays of planners.descent.descend, written row by row.
struct PathArrays {
  PathArrays(const bp::object& q, const bp::object& path, const bp::object& tool,
             const bp::object& values, const bp::object& clearance, const bp::object& slack,
             Py_ssize_t nq, int task_dim, int nb_steps)
      : q(q, "q", 'd', nq, true),
        path(path, "path", 'd', -1, true),
        tool(tool, "tool_path", 'd', -1, true),
        values(values, "values", 'd', -1, true),
        clearance(clearance, "clearance", 'd', -1, true),
        slack(slack, "slack", 'd', -1, true) {
    if (nb_steps > this->values.size() || nb_steps > this->clearance.size() ||
        nb_steps > this->slack.size() || this->path.size() < nb_steps * nq ||
        this->tool.size() < nb_steps * task_dim)
      raise(PyExc_ValueError, "the path arrays must hold nb_steps points");
  }
  Array q, path, tool, values, clearance, slack;
};

// The descent loop of planners/descent.py over a ToolField: steps from point k while no
// stopping rule can apply. control(v, slack) computes the velocity at the field's last
// evaluation, or returns false to stop. Returns (k, velocity, slack): the first point left to
// the Python loop and, when a stopping rule on the control itself stopped the loop, the
// control computed there (else None).
template <class ControlFn>
bp::tuple descend(ToolField& field, ControlFn&& control, double epsilon, double tolerance,
                  int k, int nb_steps, double seconds_left, PathArrays& out) {
  const Py_ssize_t nq = field.nv();
  const int dim = field.task_dim();
  if (k < 0) raise(PyExc_ValueError, "k must be >= 0");
  const Clock::time_point deadline = deadline_after(seconds_left);
  Eigen::Map<Eigen::VectorXd> q(out.q.f(), nq);
  Eigen::VectorXd v(nq);
  bool computed = false;
  double slack = kNaN;
  {
    NoGil released;
    for (; k < nb_steps; ++k) {
      if (!field.evaluate(q)) break;
      if (Clock::now() > deadline) break;
      slack = kNaN;
      if (!control(v, slack)) break;
      const double squared = v.squaredNorm();
      computed = true;
      if (!std::isfinite(squared) || std::sqrt(squared) < tolerance || k == nb_steps - 1) break;
      computed = false;
      double* row = out.path.f() + static_cast<Py_ssize_t>(k) * nq;
      for (Py_ssize_t j = 0; j < nq; ++j) row[j] = q[j];
      for (int j = 0; j < dim; ++j) out.tool.f()[k * dim + j] = field.position[j];
      out.values.f()[k] = field.value;
      out.clearance.f()[k] = field.minimum;
      out.slack.f()[k] = slack;
      q += epsilon * v;
    }
  }
  if (!computed) return bp::make_tuple(k, bp::object(), kNaN);
  bp::list velocity;
  for (Py_ssize_t j = 0; j < nq; ++j) velocity.append(v[j]);
  return bp::make_tuple(k, velocity, slack);
}

ToolField& field_of(const bp::object& obj) { return extract_ref<ToolField>(obj, "field"); }

// The gradient planner's steps: v = -J^T (grad U_attr + alpha grad U_rep).
class ToolDescent {
 public:
  ToolDescent(bp::object field, double epsilon, double tolerance)
      : keep_(field), field_(field_of(field)), epsilon_(epsilon), tolerance_(tolerance) {}

  bp::tuple advance(bp::object q, int k, int nb_steps, double seconds_left, bp::object path,
                    bp::object tool, bp::object values, bp::object clearance,
                    bp::object slack) {
    PathArrays out(q, path, tool, values, clearance, slack, field_.nv(), field_.task_dim(),
                   nb_steps);
    auto control = [this](Eigen::VectorXd& v, double&) {
      v.noalias() = -field_.jacobian.transpose() * field_.total_gradient;
      return true;
    };
    return descend(field_, control, epsilon_, tolerance_, k, nb_steps, seconds_left, out);
  }

 private:
  bp::object keep_;
  ToolField& field_;
  double epsilon_, tolerance_;
};

// OSQP's C API, taken from the library the osqp Python package has loaded.
struct OsqpApi {
  using Setup = OSQPInt (*)(OSQPSolver**, const OSQPCscMatrix*, const OSQPFloat*,
                            const OSQPCscMatrix*, const OSQPFloat*, const OSQPFloat*, OSQPInt,
                            OSQPInt, const OSQPSettings*);
  using Solve = OSQPInt (*)(OSQPSolver*);
  using Cleanup = OSQPInt (*)(OSQPSolver*);
  using UpdateVec = OSQPInt (*)(OSQPSolver*, const OSQPFloat*, const OSQPFloat*,
                                const OSQPFloat*);
  using UpdateMat = OSQPInt (*)(OSQPSolver*, const OSQPFloat*, const OSQPInt*, OSQPInt,
                                const OSQPFloat*, const OSQPInt*, OSQPInt);
  using Defaults = void (*)(OSQPSettings*);
  using UpdateSettings = OSQPInt (*)(OSQPSolver*, const OSQPSettings*);
  using Version = const char* (*)();

  explicit OsqpApi(const std::string& library) {
    void* handle = dlopen(library.c_str(), RTLD_NOW | RTLD_NOLOAD);
    if (handle == nullptr)
      raise(PyExc_RuntimeError, "OSQP's library " + library + " is not loaded (import osqp)");
    setup = symbol<Setup>(handle, "osqp_setup");
    solve = symbol<Solve>(handle, "osqp_solve");
    cleanup = symbol<Cleanup>(handle, "osqp_cleanup");
    update_vec = symbol<UpdateVec>(handle, "osqp_update_data_vec");
    update_mat = symbol<UpdateMat>(handle, "osqp_update_data_mat");
    defaults = symbol<Defaults>(handle, "osqp_set_default_settings");
    update_settings = symbol<UpdateSettings>(handle, "osqp_update_settings");
    const std::string version = symbol<Version>(handle, "osqp_version")();
    dlclose(handle);  // the osqp package keeps the library loaded
    if (version.rfind("1.", 0) != 0)
      raise(PyExc_RuntimeError, "the compiled CLF-CBF loop reads OSQP 1.x, found " + version);
  }

  template <class F>
  static F symbol(void* handle, const char* name) {
    void* found = dlsym(handle, name);
    if (found == nullptr) raise(PyExc_RuntimeError, std::string("OSQP has no ") + name);
    return reinterpret_cast<F>(found);
  }

  Setup setup;
  Solve solve;
  Cleanup cleanup;
  UpdateVec update_vec;
  UpdateMat update_mat;
  Defaults defaults;
  UpdateSettings update_settings;
};

// The CLF-CBF planner's steps (planners/clfcbf.py) for a tool point without limit rows:
// z = (u, delta), min ||u||^2 + m delta^2 s.t. the CLF row and one CBF row per obstacle, set
// up once and updated at every step, each step solved loosely and polished, and the polished
// point kept only when exact; otherwise warm retries, then a fresh tight problem.
class ClfCbfToolLoop {
 public:
  // Args (Python): field, epsilon, tolerance, c_v, c_h, slack_weight, osqp_library (path of
  // the loaded OSQP module), infinity (OSQP's), fast_eps, check_termination, retry_eps
  // (float64 array), tight_eps, max_iter, exact_residual.
  ClfCbfToolLoop(bp::object field, double epsilon, double tolerance, double c_v, double c_h,
                 double slack_weight, std::string osqp_library, double infinity,
                 double fast_eps, int check_termination, bp::object retry_eps,
                 double tight_eps, int max_iter, double exact_residual)
      : keep_(field),
        field_(field_of(field)),
        api_(osqp_library),
        epsilon_(epsilon),
        tolerance_(tolerance),
        c_v_(c_v),
        c_h_(c_h),
        infinity_(infinity),
        exact_residual_(exact_residual),
        nv_(static_cast<OSQPInt>(field_.nv())),
        rows_(static_cast<OSQPInt>(1 + field_.obstacles())),
        row_(field_.nv()) {
    const OSQPInt cols = nv_ + 1;
    cost_.assign(cols, 2.0);
    cost_[nv_] = 2.0 * slack_weight;
    linear_.assign(cols, 0.0);
    for (OSQPInt j = 0; j <= cols; ++j) p_pointers_.push_back(j);
    for (OSQPInt j = 0; j < cols; ++j) p_indices_.push_back(j);
    for (OSQPInt j = 0; j <= cols; ++j) a_pointers_.push_back(j * rows_);
    for (OSQPInt j = 0; j < cols; ++j)
      for (OSQPInt i = 0; i < rows_; ++i) a_indices_.push_back(i);
    a_.assign(static_cast<std::size_t>(rows_ * cols), 0.0);
    a_[static_cast<std::size_t>(nv_ * rows_)] = -1.0;  // the slack's -1 in the CLF row
    lower_.assign(rows_, -infinity_);
    upper_.assign(rows_, infinity_);
    auto settings = [&](double eps, bool loose) {
      OSQPSettings s;
      api_.defaults(&s);
      s.verbose = 0;
      s.eps_abs = eps;
      s.eps_rel = eps;
      s.polishing = 1;
      s.warm_starting = 1;
      s.max_iter = max_iter;
      if (loose) s.check_termination = check_termination;
      return s;
    };
    fast_ = settings(fast_eps, true);
    Array retry(retry_eps, "retry_eps", 'd', -1, false);
    for (Py_ssize_t i = 0; i < retry.size(); ++i) retries_.push_back(settings(retry.f()[i], true));
    tight_ = settings(tight_eps, false);
  }
  ClfCbfToolLoop(const ClfCbfToolLoop&) = delete;
  ClfCbfToolLoop& operator=(const ClfCbfToolLoop&) = delete;
  ~ClfCbfToolLoop() { reset(); }

  bp::tuple advance(bp::object q, int k, int nb_steps, double seconds_left, bp::object path,
                    bp::object tool, bp::object values, bp::object clearance,
                    bp::object slack) {
    PathArrays out(q, path, tool, values, clearance, slack, field_.nv(), field_.task_dim(),
                   nb_steps);
    auto control = [this](Eigen::VectorXd& v, double& delta) { return step(v, delta); };
    return descend(field_, control, epsilon_, tolerance_, k, nb_steps, seconds_left, out);
  }

 private:
  // Fills the QP at the field's last evaluation and solves it; false when no exact solution
  // came out (the Python loop then solves that point and reports why).
  bool step(Eigen::VectorXd& v, double& delta) {
    const std::size_t rows = static_cast<std::size_t>(rows_);
    row_.noalias() = field_.jacobian.transpose() * field_.attractive_gradient;
    for (OSQPInt j = 0; j < nv_; ++j) a_[j * rows] = row_[j];
    for (std::size_t i = 0; i + 1 < rows; ++i) {
      row_.noalias() = field_.jacobian.transpose() * field_.distance_gradient(i);
      for (OSQPInt j = 0; j < nv_; ++j) a_[j * rows + 1 + i] = row_[j];
      lower_[1 + i] = std::max(-c_h_ * field_.distance(i), -infinity_);
    }
    upper_[0] = std::min(-c_v_ * field_.attractive, infinity_);
    for (const double a : a_)
      if (!std::isfinite(a)) return false;
    for (std::size_t i = 0; i < rows; ++i)
      if (!(lower_[i] <= upper_[i])) return false;
    if (solver_ == nullptr) {
      if (!fresh(fast_)) return false;
    } else if (api_.update_vec(solver_, nullptr, lower_.data(), upper_.data()) != 0 ||
               api_.update_mat(solver_, nullptr, nullptr, 0, a_.data(), nullptr,
                               static_cast<OSQPInt>(a_.size())) != 0) {
      reset();
      return false;
    }
    api_.solve(solver_);
    if (!exact()) {
      bool found = false;
      for (const OSQPSettings& s : retries_) {
        api_.update_settings(solver_, &s);
        api_.solve(solver_);
        if ((found = exact())) break;
      }
      if (!found) {
        if (!fresh(tight_)) return false;
        api_.solve(solver_);
      }
      api_.update_settings(solver_, &fast_);
      if (solver_->info->status_val != OSQP_SOLVED) return false;
    }
    const OSQPFloat* x = solver_->solution->x;
    for (OSQPInt j = 0; j < nv_; ++j) v[j] = x[j];
    delta = x[nv_];
    return true;
  }

  bool exact() const {
    const OSQPInfo* info = solver_->info;
    return info->status_val == OSQP_SOLVED && info->status_polish == 1 &&
           info->prim_res <= exact_residual_ && info->dual_res <= exact_residual_;
  }

  bool fresh(const OSQPSettings& settings) {
    reset();
    const OSQPInt cols = nv_ + 1;
    OSQPCscMatrix p{cols, cols, p_pointers_.data(), p_indices_.data(), cost_.data(),
                    cols, -1, 0};
    OSQPCscMatrix a{rows_, cols, a_pointers_.data(), a_indices_.data(), a_.data(),
                    static_cast<OSQPInt>(a_.size()), -1, 0};
    if (api_.setup(&solver_, &p, linear_.data(), &a, lower_.data(), upper_.data(), rows_, cols,
                   &settings) != 0) {
      reset();
      return false;
    }
    return true;
  }

  void reset() {
    if (solver_ != nullptr) api_.cleanup(solver_);
    solver_ = nullptr;
  }

  bp::object keep_;
  ToolField& field_;
  OsqpApi api_;
  double epsilon_, tolerance_, c_v_, c_h_, infinity_, exact_residual_;
  OSQPInt nv_, rows_;
  Eigen::VectorXd row_;  // one row of A, (nv,)
  std::vector<OSQPFloat> cost_, linear_, a_, lower_, upper_;
  std::vector<OSQPInt> p_pointers_, p_indices_, a_pointers_, a_indices_;
  OSQPSettings fast_{}, tight_{};
  std::vector<OSQPSettings> retries_;
  OSQPSolver* solver_ = nullptr;
};

// Status codes of sweep_point_spheres, in the order the loop checks them.
enum Code : long long {
  kRunning = 0,
  kNonFinitePoint = 1,
  kCollision = 2,
  kNonFiniteControl = 3,
  kConverged = 4,
  kStalled = 5,
  kMaxSteps = 6,
  kTimedOut = 7,
};

// Every cell of a point-robot sweep among spheres at once (see planners/sweep.py). Writes each
// cell's code, steps, smallest clearance and final point; x holds the starts and ends with the
// final points.
void sweep_point_spheres(bp::object centers_obj, bp::object radius_obj, bp::object sign_obj,
                         bp::object eta_obj, bp::object x_obj, bp::object goal_obj,
                         bp::object alpha_obj, bp::object eps_obj, bp::object conic_obj,
                         int nb_steps, double tolerance, double goal_tolerance,
                         double seconds_left, bp::object code_obj, bp::object steps_obj,
                         bp::object clear_obj) {
  Array radius(radius_obj, "radius", 'd', -1, false);
  const Py_ssize_t ns = radius.size();
  Array centers(centers_obj, "centers", 'd', 2 * ns, false);
  Array sign(sign_obj, "sign", 'd', ns, false), eta(eta_obj, "influence", 'd', ns, false);
  Array alpha(alpha_obj, "alpha", 'd', -1, false);
  const Py_ssize_t m = alpha.size();
  Array x(x_obj, "x", 'd', 2 * m, true), goal(goal_obj, "goal", 'd', 2 * m, false);
  Array eps(eps_obj, "epsilon", 'd', m, false), conic(conic_obj, "conic", 'd', m, false);
  Array code(code_obj, "code", 'i', m, true), steps(steps_obj, "steps", 'i', m, true);
  Array clear(clear_obj, "min_clearance", 'd', m, true);
  const Clock::time_point deadline = deadline_after(seconds_left);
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
      Code found = kRunning;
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
  bp::class_<ToolField, boost::noncopyable>(
      "ToolField", "Kinematics, distances and potentials of a tool point among obstacles.",
      bp::init<bp::object, bp::object, int, bp::object, bp::list, bp::list, bp::object,
               bp::object, bp::object, bp::object, bp::object, bp::object, int, double, int>());
  bp::class_<ToolDescent, boost::noncopyable>(
      "ToolDescent", "The gradient planner's steps over a ToolField.",
      bp::init<bp::object, double, double>())
      .def("advance", &ToolDescent::advance,
           "Step while no stopping rule can apply; returns the first point left.");
  bp::class_<ClfCbfToolLoop, boost::noncopyable>(
      "ClfCbfToolLoop", "The CLF-CBF planner's steps over a ToolField, one OSQP problem.",
      bp::init<bp::object, double, double, double, double, double, std::string, double, double,
               int, bp::object, double, int, double>())
      .def("advance", &ClfCbfToolLoop::advance,
           "Step while no stopping rule can apply; returns the first point left.");
  bp::def("sweep_point_spheres", &sweep_point_spheres,
          "Every cell of a point-robot sweep among spheres at once.");
}
