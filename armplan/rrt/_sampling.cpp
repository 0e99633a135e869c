// rrt._sampling: collision checking built for sampling (include/armplan/sampling.hpp) and
// RRT-Connect with certified shortcuts over it (include/armplan/connect.hpp), wrapped by
// rrt/collision.py and rrt/search.py. The search runs with the GIL released and calls the
// compiled checks directly.

#include <Python.h>

#include <boost/python.hpp>

#include <chrono>
#include <cmath>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/geometry.hpp>

#include "armplan/connect.hpp"
#include "armplan/sampling.hpp"
#include "armplan/support.hpp"

namespace bp = boost::python;

namespace {

using armplan_native::Array;
using armplan_native::extract_ref;
using armplan_native::GeometryPtr;
using armplan_native::MotionOutcome;
using armplan_native::Nearest;
using armplan_native::NoGil;
using armplan_native::raise;
using armplan_native::Random;
using armplan_native::RrtConnect;
using armplan_native::SampleBody;
using armplan_native::SampleModel;
using armplan_native::SampleObstacle;
using armplan_native::SampleScene;
using armplan_native::SearchEnd;
using armplan_native::SearchOutcome;
using armplan_native::Stop;

Eigen::VectorXd vector(const bp::object& obj, const char* name, long n) {
  Array a(obj, name, 'd', n, false);
  return Eigen::Map<const Eigen::VectorXd>(a.f(), n);
}

// A SampleScene over Python objects: the robot's pinocchio Model, a GeometryModel whose first
// n_bodies objects are the robot's bodies (the rest obstacles fixed to the universe, placed in
// the world), each body's core points (joint frame) and radius, the enclosures, the self pairs,
// the rows' motion weights (rows, nv), the margin and resolution [m], the evaluation cap of
// one motion check and the finest spacing of its probes [rad], the rows left out of every check
// (allowed collisions) and the distance they read [m].
class PyScene {
 public:
  PyScene(const bp::object& model, const bp::object& geometry_model, long n_bodies,
          const bp::object& core_points, const bp::object& core_radius,
          const bp::object& enclosure_center, const bp::object& enclosure_radius,
          const bp::object& self_pairs, const bp::object& weights, double margin,
          double resolution, long max_evaluations, double probe_step,
          const bp::object& unchecked, double unchecked_distance)
      : keep_(bp::make_tuple(model, geometry_model)) {
    const SampleModel& m = extract_ref<SampleModel>(model, "model");
    const auto& geometry = extract_ref<pinocchio::GeometryModel>(geometry_model, "geometry_model");
    const long ngeoms = static_cast<long>(geometry.geometryObjects.size());
    if (n_bodies < 0 || n_bodies > ngeoms) raise(PyExc_ValueError, "n_bodies out of range");
    if (!(margin >= 0.0 && resolution > 0.0 && max_evaluations > 0 && probe_step > 0.0))
      raise(PyExc_ValueError,
            "need margin >= 0, resolution > 0, max_evaluations > 0 and probe_step > 0");
    for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(m.njoints); ++j)
      if (m.joints[j].nq() != 1 || m.joints[j].nv() != 1)
        raise(PyExc_ValueError, "every joint must have one configuration value");
    Array radius(core_radius, "core_radius", 'd', n_bodies, false);
    if (bp::len(core_points) != n_bodies)
      raise(PyExc_ValueError, "core_points must have one entry per body");
    std::vector<SampleBody> bodies;
    for (long b = 0; b < n_bodies; ++b) {
      const pinocchio::GeometryObject& g = geometry.geometryObjects[static_cast<std::size_t>(b)];
      SampleBody body;
      body.joint = g.parentJoint;
      body.placement = g.placement;
      body.geometry = g.geometry;
      Array pts(core_points[b], "core_points[b]", 'd', -1, false, 3);
      for (Py_ssize_t k = 0; k < pts.size() / 3; ++k)
        body.core.emplace_back(pts.f()[3 * k], pts.f()[3 * k + 1], pts.f()[3 * k + 2]);
      if (body.core.empty()) raise(PyExc_ValueError, "a body needs core points");
      body.core_radius = radius.f()[b];
      const armplan_native::Ball ball = armplan_native::ball_around(body.core, body.core_radius);
      body.sphere_center = ball.center;
      body.sphere_radius = ball.radius;
      std::tie(body.box_center, body.box_half) = armplan_native::local_box(*body.geometry);
      bodies.push_back(std::move(body));
    }
    std::vector<SampleObstacle> obstacles;
    for (long o = n_bodies; o < ngeoms; ++o) {
      const pinocchio::GeometryObject& g = geometry.geometryObjects[static_cast<std::size_t>(o)];
      if (g.parentJoint != 0) raise(PyExc_ValueError, "obstacles must be fixed to the universe");
      SampleObstacle obstacle;
      obstacle.geometry = g.geometry;
      obstacle.tf = coal::Transform3s(g.placement.rotation(), g.placement.translation());
      const auto [center, half] = armplan_native::local_box(*g.geometry);
      obstacle.box.rot = g.placement.rotation();
      obstacle.box.center = g.placement.act(center);
      obstacle.box.half = half;
      const Eigen::Vector3d reach = obstacle.box.rot.cwiseAbs() * half;
      obstacle.lo = obstacle.box.center - reach;
      obstacle.hi = obstacle.box.center + reach;
      obstacles.push_back(std::move(obstacle));
    }
    Array er(enclosure_radius, "enclosure_radius", 'd', -1, false);
    Array ec(enclosure_center, "enclosure_center", 'd', 3 * er.size(), false);
    std::vector<Eigen::Vector3d> centers;
    std::vector<double> radii;
    for (Py_ssize_t e = 0; e < er.size(); ++e) {
      centers.emplace_back(ec.f()[3 * e], ec.f()[3 * e + 1], ec.f()[3 * e + 2]);
      radii.push_back(er.f()[e]);
    }
    Array sp(self_pairs, "self_pairs", 'i', -1, false);
    std::vector<std::pair<int, int>> pairs;
    for (Py_ssize_t k = 0; k + 1 < sp.size(); k += 2) {
      const long long a = sp.i()[k], b = sp.i()[k + 1];
      if (a < 0 || b < 0 || a >= n_bodies || b >= n_bodies || a == b)
        raise(PyExc_ValueError, "a self pair must name two different bodies");
      pairs.emplace_back(static_cast<int>(a), static_cast<int>(b));
    }
    const long rows = (ngeoms - n_bodies) * n_bodies + static_cast<long>(pairs.size()) +
                      static_cast<long>(radii.size()) * n_bodies;
    Array w(weights, "weights", 'd', rows * m.nv, false);
    Eigen::MatrixXd wm(rows, m.nv);
    for (long r = 0; r < rows; ++r)
      for (long j = 0; j < m.nv; ++j) wm(r, j) = w.f()[r * m.nv + j];
    Array u(unchecked, "unchecked", 'i', -1, false);
    std::vector<long> left_out;
    for (Py_ssize_t k = 0; k < u.size(); ++k) {
      if (u.i()[k] < 0 || u.i()[k] >= rows)
        raise(PyExc_ValueError, "unchecked row " + std::to_string(u.i()[k]) + " is not a row");
      left_out.push_back(static_cast<long>(u.i()[k]));
    }
    scene_ = std::make_unique<SampleScene>(m, std::move(bodies), std::move(obstacles),
                                           std::move(pairs), std::move(centers),
                                           std::move(radii), std::move(wm), margin, resolution,
                                           max_evaluations, probe_step, std::move(left_out),
                                           unchecked_distance);
  }

  SampleScene& scene() { return *scene_; }
  long nq() const { return scene_->nq(); }
  std::size_t n_rows() const { return scene_->n_rows(); }

  bool valid(const bp::object& q) {
    const Eigen::VectorXd x = vector(q, "q", nq());
    return scene_->valid(x);
  }

  bp::tuple motion(const bp::object& qa, const bp::object& qb) {
    const Eigen::VectorXd a = vector(qa, "qa", nq()), b = vector(qb, "qb", nq());
    MotionOutcome out;
    {
      NoGil unlocked;
      out = scene_->motion(a, b);
    }
    return bp::make_tuple(out.clear, out.capped, out.parameter, out.row, out.distance,
                          out.evaluations);
  }

  // The straight motions between consecutive points (n, nq), in order, until one is not
  // certified: (index of that motion's first point or -1, then motion()'s outcome of it).
  bp::tuple path(const bp::object& points) {
    const long n_q = nq();
    Array p(points, "points", 'd', -1, false, n_q);
    const Py_ssize_t n = p.size() / n_q;
    long failed = -1;
    MotionOutcome out;
    {
      NoGil unlocked;
      Eigen::VectorXd qa(n_q), qb(n_q);
      for (Py_ssize_t i = 0; i + 1 < n; ++i) {
        qa = Eigen::Map<const Eigen::VectorXd>(p.f() + i * n_q, n_q);
        qb = Eigen::Map<const Eigen::VectorXd>(p.f() + (i + 1) * n_q, n_q);
        out = scene_->motion(qa, qb);
        if (!out.clear) {
          failed = static_cast<long>(i);
          break;
        }
      }
    }
    return bp::make_tuple(failed, out.clear, out.capped, out.parameter, out.row, out.distance,
                          out.evaluations);
  }

  bp::tuple nearest(const bp::object& q) {
    const Eigen::VectorXd x = vector(q, "q", nq());
    const Nearest out = scene_->nearest(x);
    return bp::make_tuple(out.distance, out.row);
  }

  void distances(const bp::object& q, const bp::object& out) {
    const Eigen::VectorXd x = vector(q, "q", nq());
    Array d(out, "out", 'd', static_cast<Py_ssize_t>(n_rows()), true);
    scene_->distances(x, d.f());
  }

  // Along points (n, nq): each point's tool frame position (n, 3), smallest distance and its
  // row (n,), and the sum over rows of 1/2 (1/h - 1/eta)^2 for h = d - margin < eta (influence
  // per row), NaN where the smallest h is <= 0.
  void evaluate_path(const bp::object& points, long frame, const bp::object& influence,
                     const bp::object& tool, const bp::object& clearance, const bp::object& row,
                     const bp::object& repulsive) {
    const long n_q = nq();
    Array p(points, "points", 'd', -1, false, n_q);
    const Py_ssize_t n = p.size() / n_q;
    const auto rows = static_cast<Py_ssize_t>(n_rows());
    Array eta(influence, "influence", 'd', rows, false);
    Array t(tool, "tool", 'd', 3 * n, true, 3);
    Array c(clearance, "clearance", 'd', n, true);
    Array r(row, "row", 'i', n, true);
    Array u(repulsive, "repulsive", 'd', n, true);
    const SampleModel& m = scene_->model();
    if (frame < 0 || frame >= static_cast<long>(m.nframes)) raise(PyExc_ValueError, "frame out of range");
    double reach = 0.0;
    for (Py_ssize_t k = 0; k < rows; ++k) reach = std::max(reach, eta.f()[k]);
    reach += scene_->margin();
    NoGil unlocked;
    std::vector<std::pair<int, double>> near;
    const double margin = scene_->margin();
    for (Py_ssize_t i = 0; i < n; ++i) {
      const Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(p.f() + i * n_q, n_q);
      scene_->place(q);
      const auto id = static_cast<pinocchio::FrameIndex>(frame);
      const pinocchio::SE3 placement = pinocchio::updateFramePlacement(m, scene_->data(), id);
      for (int k = 0; k < 3; ++k) t.f()[3 * i + k] = placement.translation()[k];
      near.clear();
      const Nearest best = scene_->nearest_along(reach, near);
      c.f()[i] = best.distance;
      r.i()[i] = best.row;
      if (best.row >= 0 && !(best.distance - margin > 0.0)) {
        u.f()[i] = std::numeric_limits<double>::quiet_NaN();
        continue;
      }
      std::sort(near.begin(), near.end());
      double value = 0.0;
      for (const auto& [k, d] : near) {
        const double h = d - margin, limit = eta.f()[k];
        if (!(h < limit)) continue;
        const double gap = 1.0 / h - 1.0 / limit;
        value += gap * gap;
      }
      u.f()[i] = 0.5 * value;
    }
  }

  // Each state check of points (n, nq) timed on its own (seconds into out, answers into valid),
  // for the benchmark rows: no Python between the clock's readings.
  void time_states(const bp::object& points, const bp::object& out, const bp::object& valid) {
    const long n_q = nq();
    Array p(points, "points", 'd', -1, false, n_q);
    const Py_ssize_t n = p.size() / n_q;
    Array o(out, "out", 'd', n, true);
    Array v(valid, "valid", 'i', n, true);
    NoGil unlocked;
    Eigen::VectorXd q(n_q);
    for (Py_ssize_t i = 0; i < n; ++i) {
      q = Eigen::Map<const Eigen::VectorXd>(p.f() + i * n_q, n_q);
      const auto began = std::chrono::steady_clock::now();
      v.i()[i] = scene_->valid(q) ? 1 : 0;
      o.f()[i] = std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count();
    }
  }

  // Each motion check starts[i] -> ends[i] timed on its own (seconds into out, answers into
  // clear).
  void time_motions(const bp::object& starts, const bp::object& ends, const bp::object& out,
                    const bp::object& clear) {
    const long n_q = nq();
    Array a(starts, "starts", 'd', -1, false, n_q);
    const Py_ssize_t n = a.size() / n_q;
    Array b(ends, "ends", 'd', n * n_q, false, n_q);
    Array o(out, "out", 'd', n, true);
    Array c(clear, "clear", 'i', n, true);
    NoGil unlocked;
    Eigen::VectorXd qa(n_q), qb(n_q);
    for (Py_ssize_t i = 0; i < n; ++i) {
      qa = Eigen::Map<const Eigen::VectorXd>(a.f() + i * n_q, n_q);
      qb = Eigen::Map<const Eigen::VectorXd>(b.f() + i * n_q, n_q);
      const auto began = std::chrono::steady_clock::now();
      c.i()[i] = scene_->motion(qa, qb).clear ? 1 : 0;
      o.f()[i] = std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count();
    }
  }

  bp::tuple counters() const {
    return bp::make_tuple(scene_->states(), scene_->motions(), scene_->evaluations(),
                          scene_->narrow(), scene_->capped());
  }
  void reset_counters() { scene_->reset_counters(); }

 private:
  bp::tuple keep_;
  std::unique_ptr<SampleScene> scene_;
};

std::vector<Eigen::VectorXd> rows_of(const bp::object& points, long nq, const char* name) {
  Array p(points, name, 'd', -1, false, nq);
  std::vector<Eigen::VectorXd> out;
  for (Py_ssize_t i = 0; i < p.size() / nq; ++i)
    out.emplace_back(Eigen::Map<const Eigen::VectorXd>(p.f() + i * nq, nq));
  return out;
}

bp::list listed(const std::vector<Eigen::VectorXd>& path) {
  bp::list out;
  for (const Eigen::VectorXd& q : path) {
    bp::list row;
    for (Eigen::Index j = 0; j < q.size(); ++j) row.append(q[j]);
    out.append(row);
  }
  return out;
}

const char* end_name(SearchEnd end) {
  switch (end) {
    case SearchEnd::kConnected: return "connected";
    case SearchEnd::kTimedOut: return "timed_out";
    case SearchEnd::kCancelled: return "cancelled";
    case SearchEnd::kInvalidStart: return "invalid_start";
    case SearchEnd::kInvalidGoal: return "invalid_goal";
  }
  return "timed_out";
}

// RRT-Connect from start to any of goals (k, nq) within time_limit [s]; cancel: None or a
// one-value int64 array set non-zero from another thread. Then, if shorten, the greedy
// certified shortcuts and `attempts` random ones (seeded from seed + 1), ending early after
// `patience` failed in a row. Returns (end, path, goal,
// iterations, nodes, search seconds, raw path (before shortcuts)).
bp::tuple connect(PyScene& py, const bp::object& start, const bp::object& goals, double range,
                  long long seed, double time_limit, const bp::object& cancel, bool shorten,
                  long attempts, long patience) {
  const long nq = py.nq();
  const Eigen::VectorXd q0 = vector(start, "start", nq);
  const std::vector<Eigen::VectorXd> targets = rows_of(goals, nq, "goals");
  if (targets.empty()) raise(PyExc_ValueError, "goals must hold one configuration at least");
  if (!(range > 0.0 && std::isfinite(range))) raise(PyExc_ValueError, "range must be > 0");
  if (!(time_limit > 0.0)) raise(PyExc_ValueError, "time_limit must be > 0");
  if (seed < 0) raise(PyExc_ValueError, "seed must be >= 0");
  std::unique_ptr<Array> flag;
  Stop stop;
  if (!cancel.is_none()) {
    flag = std::make_unique<Array>(cancel, "cancel", 'i', 1, false);
    stop.cancel = flag->i();
  }
  stop.deadline = std::chrono::steady_clock::now() +
                  std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                      std::chrono::duration<double>(time_limit));
  SearchOutcome out;
  std::vector<Eigen::VectorXd> shortened;
  {
    NoGil unlocked;
    RrtConnect search(py.scene(), range, static_cast<std::uint64_t>(seed));
    out = search.run(q0, targets, stop);
    if (out.end == SearchEnd::kConnected && shorten) {
      Random random(static_cast<std::uint64_t>(seed) + 1);
      shortened = armplan_native::shortcut(py.scene(), out.path, attempts, patience, random);
    }
  }
  if (!shorten) shortened = out.path;
  return bp::make_tuple(end_name(out.end), listed(shortened), out.goal, out.iterations,
                        out.nodes, out.seconds, listed(out.path));
}

}  // namespace

BOOST_PYTHON_MODULE(_sampling) {
  bp::class_<PyScene, boost::noncopyable>(
      "Scene", "Collision checks built for sampling over a robot's bodies and obstacles.",
      bp::init<bp::object, bp::object, long, bp::object, bp::object, bp::object, bp::object,
               bp::object, bp::object, double, double, long, double, bp::object, double>(
          bp::args("self", "model", "geometry_model", "n_bodies", "core_points", "core_radius",
                   "enclosure_center", "enclosure_radius", "self_pairs", "weights", "margin",
                   "resolution", "max_evaluations", "probe_step", "unchecked",
                   "unchecked_distance")))
      .add_property("n_rows", &PyScene::n_rows)
      .add_property("counters", &PyScene::counters)
      .def("reset_counters", &PyScene::reset_counters, bp::args("self"))
      .def("valid", &PyScene::valid, bp::args("self", "q"),
           "Whether q is within the limits and every row above margin + resolution.")
      .def("motion", &PyScene::motion, bp::args("self", "qa", "qb"),
           "(clear, capped, parameter, row, distance, evaluations) of the motion qa -> qb.")
      .def("nearest", &PyScene::nearest, bp::args("self", "q"), "(distance, row) at q.")
      .def("path", &PyScene::path, bp::args("self", "points"),
           "(first motion not certified or -1, and its outcome) along a polyline.")
      .def("distances", &PyScene::distances, bp::args("self", "q", "out"),
           "Every row's signed distance at q into out.")
      .def("time_states", &PyScene::time_states, bp::args("self", "points", "out", "valid"),
           "Each state check of points timed on its own [s].")
      .def("time_motions", &PyScene::time_motions,
           bp::args("self", "starts", "ends", "out", "clear"),
           "Each motion check starts[i] -> ends[i] timed on its own [s].")
      .def("evaluate_path", &PyScene::evaluate_path,
           bp::args("self", "points", "frame", "influence", "tool", "clearance", "row",
                    "repulsive"),
           "Tool positions, smallest distances, their rows and repulsive sums along points.");
  bp::def("connect", &connect,
          bp::args("scene", "start", "goals", "range", "seed", "time_limit", "cancel",
                   "shorten", "attempts", "patience"),
          "RRT-Connect with certified shortcuts: (end, path, goal, iterations, nodes, seconds, "
          "raw_path).");
}
