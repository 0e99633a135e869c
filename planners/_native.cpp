// planners._native: compiled step loops of the gradient planner (wrapped by planners/compiled.py).
//
// ToolDescent runs the descent loop of planners/descent.py for a gradient plan that keeps the
// tool point clear: the same Pinocchio kinematics as robots.Robot.kinematics, the same coal
// distance functors, request and result objects as planners.world.DistanceField (taken from
// Python, not rebuilt), and the same formulas as planners/potentials.py. It stops at the first
// point where any stopping rule of the loop could apply and leaves that point to the Python
// loop, which evaluates it and words the verdict.
//
// sweep_point_spheres runs the batched sweep of planners/sweep.py over every cell at once,
// with the closed-form distances of a point to spheres.
//
// Both release the GIL while they run.

#include <Python.h>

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

namespace bp = boost::python;

namespace {

using Model = pinocchio::ModelTpl<double, 0, pinocchio::JointCollectionDefaultTpl>;
using Data = pinocchio::DataTpl<double, 0, pinocchio::JointCollectionDefaultTpl>;
using Clock = std::chrono::steady_clock;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

[[noreturn]] void raise(PyObject* type, const std::string& message) {
  PyErr_SetString(type, message.c_str());
  bp::throw_error_already_set();
  throw 0;  // unreachable
}

// A C-contiguous buffer of 8-byte numbers (float64 'd' or int64 'l'/'q') seen through the
// buffer protocol, checked for its size.
class Array {
 public:
  Array(const bp::object& obj, const char* name, char kind, Py_ssize_t size, bool writable) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj.ptr(), &view_, flags) != 0) bp::throw_error_already_set();
    const std::string format = view_.format ? view_.format : "B";
    const bool ok_kind = kind == 'd' ? format == "d" : (format == "l" || format == "q");
    if (view_.itemsize != 8 || !ok_kind) {
      PyBuffer_Release(&view_);
      raise(PyExc_TypeError, std::string(name) + " must be a C-contiguous " +
                                 (kind == 'd' ? "float64" : "int64") + " array");
    }
    if (size >= 0 && view_.len / 8 != size) {
      const Py_ssize_t got = view_.len / 8;
      PyBuffer_Release(&view_);
      raise(PyExc_ValueError, std::string(name) + " must have " + std::to_string(size) +
                                  " values, got " + std::to_string(got));
    }
  }
  Array(const Array&) = delete;
  Array& operator=(const Array&) = delete;
  ~Array() { PyBuffer_Release(&view_); }

  double* f() const { return static_cast<double*>(view_.buf); }
  long long* i() const { return static_cast<long long*>(view_.buf); }
  Py_ssize_t size() const { return view_.len / 8; }

 private:
  Py_buffer view_{};
};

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

template <class T>
T& extract_ref(const bp::object& obj, const char* name) {
  bp::extract<T&> got(obj);
  if (!got.check()) raise(PyExc_TypeError, std::string(name) + " has the wrong type");
  return got();
}

// The gradient descent of one plan whose tool point is kept clear of the obstacles.
class ToolDescent {
 public:
  // Args (Python): model, data (pinocchio), frame_id, point (coal shape of the tool point),
  // shapes, transforms (coal, one per obstacle), sign (float64 (n,)), centers (float64 (m, 3),
  // the sphere centers, the first m obstacles), influence (float64 (n,)), request, result (coal),
  // goal (float64 (3,)), power (1 conic, 2 quadratic), weight, epsilon, tolerance, task_dim.
  ToolDescent(bp::object model, bp::object data, int frame_id, bp::object point,
              bp::list shapes, bp::list transforms, bp::object sign, bp::object centers,
              bp::object influence, bp::object request, bp::object result, bp::object goal,
              int power, double weight, double epsilon, double tolerance, int task_dim)
      : keep_(bp::make_tuple(model, data, point, shapes, transforms, request, result)),
        model_(extract_ref<Model>(model, "model")),
        data_(extract_ref<Data>(data, "data")),
        frame_id_(static_cast<pinocchio::FrameIndex>(frame_id)),
        request_(extract_ref<coal::DistanceRequest>(request, "request")),
        result_(extract_ref<coal::DistanceResult>(result, "result")),
        power_(power),
        weight_(weight),
        epsilon_(epsilon),
        tolerance_(tolerance),
        task_dim_(task_dim),
        jacobian_(6, model_.nv) {
    if (frame_id < 0 || frame_id >= model_.nframes)
      raise(PyExc_ValueError, "frame_id is not a frame of the model");
    if (power != 1 && power != 2) raise(PyExc_ValueError, "power must be 1 or 2");
    if (task_dim < 1 || task_dim > 3) raise(PyExc_ValueError, "task_dim must be 1, 2 or 3");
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

  // Steps from point k (configuration q, updated in place) while no stopping rule can apply,
  // writing each point's configuration, tool position, potential and clearance into the
  // path arrays (rows k, k + 1, ...). Returns the index of the first point left to Python.
  int advance(bp::object q_obj, int k, int nb_steps, double seconds_left, bp::object path_obj,
              bp::object tool_obj, bp::object values_obj, bp::object clearance_obj) {
    const Py_ssize_t nq = model_.nq;
    Array q(q_obj, "q", 'd', nq, true);
    Array path(path_obj, "path", 'd', -1, true), tool(tool_obj, "tool_path", 'd', -1, true);
    Array values(values_obj, "values", 'd', -1, true);
    Array clearance(clearance_obj, "clearance", 'd', -1, true);
    if (k < 0 || nb_steps > values.size() || nb_steps > clearance.size() ||
        path.size() < nb_steps * nq || tool.size() < nb_steps * task_dim_)
      raise(PyExc_ValueError, "the path arrays must hold nb_steps points");
    if (model_.nq != model_.nv) raise(PyExc_ValueError, "the model must have nq == nv");
    const Clock::time_point deadline = deadline_after(seconds_left);
    NoGil released;
    Eigen::Map<Eigen::VectorXd> qv(q.f(), nq);
    Eigen::VectorXd v(model_.nv);
    coal::Transform3s point_tf;
    for (; k < nb_steps; ++k) {
      pinocchio::computeJointJacobians(model_, data_, qv);
      pinocchio::updateFramePlacements(model_, data_);
      jacobian_.setZero();
      pinocchio::getFrameJacobian(model_, data_, frame_id_, pinocchio::LOCAL_WORLD_ALIGNED,
                                  jacobian_);
      const Eigen::Vector3d p = data_.oMf[frame_id_].translation();
      if (!qv.allFinite() || !p.allFinite()) break;
      point_tf.setTranslation(p);
      double minimum = kInf;
      bool undefined = false;
      for (std::size_t i = 0; i < pairs_.size(); ++i) {
        double d = pairs_[i](point_tf, *transforms_[i], request_, result_);
        Eigen::Vector3d grad = result_.normal;
        if (i < centers_.size() && p == centers_[i]) grad.setZero();
        d *= sign_[i];
        grad *= -sign_[i];
        distance_[i] = d;
        gradient_[i] = grad;
        undefined = undefined || !std::isfinite(d) || d <= 0.0;
        minimum = std::min(minimum, d);
      }
      if (undefined) break;  // collision, touching or no distance: the Python loop says which
      if (Clock::now() > deadline) break;
      const Eigen::Vector3d e = p - goal_;
      const double dist = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
      double value;
      Eigen::Vector3d task;
      if (power_ == 2) {
        value = dist * dist;
        task = 2.0 * e;
      } else if (dist == 0.0) {
        value = 0.0;
        task.setZero();
      } else {
        value = dist;
        task = e / dist;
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
      value += weight_ * (0.5 * rep_value);
      task += weight_ * rep;
      v.noalias() = -jacobian_.topRows<3>().transpose() * task;
      const double squared = v.squaredNorm();
      if (!std::isfinite(squared) || std::sqrt(squared) < tolerance_ || k == nb_steps - 1) break;
      double* row = path.f() + static_cast<Py_ssize_t>(k) * nq;
      for (Py_ssize_t j = 0; j < nq; ++j) row[j] = qv[j];
      for (int j = 0; j < task_dim_; ++j) tool.f()[k * task_dim_ + j] = p[j];
      values.f()[k] = value;
      clearance.f()[k] = minimum;
      qv += epsilon_ * v;
    }
    return k;
  }

 private:
  bp::tuple keep_;  // the Python objects whose C++ objects this loop uses
  const Model& model_;
  Data& data_;
  pinocchio::FrameIndex frame_id_;
  const coal::DistanceRequest& request_;
  coal::DistanceResult& result_;
  std::vector<coal::ComputeDistance> pairs_;
  std::vector<const coal::Transform3s*> transforms_;
  std::vector<double> sign_, influence_;
  std::vector<Eigen::Vector3d> centers_;
  Eigen::Vector3d goal_;
  int power_;
  double weight_, epsilon_, tolerance_;
  int task_dim_;
  pinocchio::Data::Matrix6x jacobian_;
  std::vector<double> distance_;
  std::vector<Eigen::Vector3d> gradient_;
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
  std::vector<double> d(ns), gx(ns), gy(ns);
  const double* c = centers.f();
  for (int k = 0; k < nb_steps && !live.empty(); ++k) {
    const bool late = Clock::now() > deadline;
    std::size_t kept = 0;
    for (const Py_ssize_t i : live) {
      double* xi = x.f() + 2 * i;
      double clr = ns ? kInf : kInf;
      bool nan = false, touching = false;
      for (Py_ssize_t s = 0; s < ns; ++s) {
        const double ox = xi[0] - c[2 * s], oy = xi[1] - c[2 * s + 1];
        const double norm = std::sqrt(ox * ox + oy * oy);
        d[s] = sign.f()[s] * (norm - radius.f()[s]);
        nan = nan || std::isnan(d[s]);
        clr = std::min(clr, d[s]);
        touching = touching || d[s] <= 0.0;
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
        const double gap = 1.0 / d[s] - 1.0 / eta.f()[s];
        const double coef = d[s] < eta.f()[s] ? gap / (d[s] * d[s]) : 0.0;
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
  bp::class_<ToolDescent, boost::noncopyable>(
      "ToolDescent",
      "The compiled gradient descent of one plan that keeps the tool point clear.",
      bp::init<bp::object, bp::object, int, bp::object, bp::list, bp::list, bp::object,
               bp::object, bp::object, bp::object, bp::object, bp::object, int, double,
               double, double, int>())
      .def("advance", &ToolDescent::advance,
           "Step while no stopping rule can apply; returns the first point left.");
  bp::def("sweep_point_spheres", &sweep_point_spheres,
          "Every cell of a point-robot sweep among spheres at once.");
}
