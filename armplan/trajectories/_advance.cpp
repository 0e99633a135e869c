// trajectories._advance: the conservative advancement of trajectories/checker.py, compiled
// (include/armplan/advance.hpp), over the rows of a robots.BodyScene (the same coal distances
// as robots.BodyScene.distances, include/armplan/body_rows.hpp, at the joint placements of
// pinocchio::forwardKinematics on the robot's own model and data, GIL released) or of a Python
// callable q -> (h, d) (any other protection, GIL held).

#include <Python.h>

#include <boost/python.hpp>

#include <memory>
#include <string>
#include <vector>

#include <pinocchio/algorithm/kinematics.hpp>

#include "armplan/advance.hpp"
#include "armplan/body_rows.hpp"
#include "armplan/support.hpp"

namespace bp = boost::python;

namespace {

using armplan_native::AdvanceOutcome;
using armplan_native::Advancer;
using armplan_native::AdvanceRules;
using armplan_native::Array;
using armplan_native::BodyRows;
using armplan_native::Curve;
using armplan_native::NoGil;
using armplan_native::raise;
using armplan_native::RowEvaluator;

// Rows `rows` of a robots.BodyScene with the margin taken off.
class SceneRows : public RowEvaluator {
 public:
  SceneRows(const bp::object& scene, const bp::object& rows, double margin)
      : rows_(scene), margin_(margin) {
    Array r(rows, "rows", 'i', -1, false);
    const auto n = static_cast<long long>(rows_.n_rows());
    for (Py_ssize_t i = 0; i < r.size(); ++i) {
      if (r.i()[i] < 0 || r.i()[i] >= n)
        raise(PyExc_ValueError, "row " + std::to_string(r.i()[i]) + " is not a row of the scene");
      picked_.push_back(static_cast<std::size_t>(r.i()[i]));
    }
    dist_.resize(rows_.n_rows());
    p1_.resize(3 * rows_.n_rows());
    p2_.resize(3 * rows_.n_rows());
    normal_.resize(3 * rows_.n_rows());
  }

  std::size_t n_rows() const override { return picked_.size(); }

  void evaluate(const Eigen::VectorXd& q, Eigen::VectorXd& h, Eigen::VectorXd& d) override {
    pinocchio::forwardKinematics(rows_.model(), rows_.data(), q);
    rows_.compute(dist_.data(), p1_.data(), p2_.data(), normal_.data(), nullptr);
    for (std::size_t i = 0; i < picked_.size(); ++i) {
      const auto r = static_cast<Eigen::Index>(i);
      d[r] = dist_[picked_[i]];
      h[r] = d[r] - margin_;
    }
  }

 private:
  BodyRows rows_;
  double margin_;
  std::vector<std::size_t> picked_;
  std::vector<double> dist_, p1_, p2_, normal_;
};

// A Python callable q (nq,) -> (h, d), each (n,), n its rows.
class CallbackRows : public RowEvaluator {
 public:
  CallbackRows(bp::object fn, std::size_t n) : fn_(std::move(fn)), n_(n) {}
  std::size_t n_rows() const override { return n_; }

  void evaluate(const Eigen::VectorXd& q, Eigen::VectorXd& h, Eigen::VectorXd& d) override {
    bp::list values;
    for (Eigen::Index j = 0; j < q.size(); ++j) values.append(q[j]);
    const bp::object out = fn_(values);
    const auto size = static_cast<Py_ssize_t>(n_);
    Array hs(out[0], "h", 'd', size, false);
    Array ds(out[1], "d", 'd', size, false);
    for (Py_ssize_t i = 0; i < size; ++i) h[i] = hs.f()[i], d[i] = ds.f()[i];
  }

 private:
  bp::object fn_;
  std::size_t n_;
};

// Checked views of a curve's arrays, and the curve over them.
struct CurveArrays {
  CurveArrays(const bp::object& coef, const bp::object& breaks, long nq)
      : breaks_(breaks, "breaks", 'd', -1, false),
        coef_(coef, "coef", 'd', 4 * (breaks_.size() - 1) * nq, false) {
    if (breaks_.size() < 2) raise(PyExc_ValueError, "breaks must have at least 2 values");
    for (Py_ssize_t k = 1; k < breaks_.size(); ++k)
      if (!(breaks_.f()[k] >= breaks_.f()[k - 1]))
        raise(PyExc_ValueError, "breaks must be increasing");
  }
  Curve curve(long nq) const {
    return Curve{coef_.f(), breaks_.f(), static_cast<long>(breaks_.size() - 1), nq};
  }

  Array breaks_;
  Array coef_;
};

class PyAdvancer {
 public:
  // source: a robots.BodyScene (rows: the scene's rows of the group) or a callable q -> (h, d)
  // of n rows (rows: range(n)); weights (n, nv); nq == nv configuration values (1-dof joints);
  // margin [m] taken off a scene's distances.
  PyAdvancer(const bp::object& source, const bp::object& rows, const bp::object& weights,
             long nq, double margin, double share, double growth, double max_share,
             double resolution, long cache_size)
      : nv_(nq), nq_(nq) {
    Array r(rows, "rows", 'i', -1, false);
    const Py_ssize_t n = r.size();
    const bool scene = PyObject_HasAttrString(source.ptr(), "geometry_model") != 0;
    if (nq < 1) raise(PyExc_ValueError, "nq must be >= 1");
    if (scene && bp::extract<long>(source.attr("robot").attr("nq"))() != nq)
      raise(PyExc_ValueError, "nq must be the scene's robot's");
    Array w(weights, "weights", 'd', n * nv_, false);
    Eigen::MatrixXd wm(n, nv_);
    for (Py_ssize_t i = 0; i < n; ++i)
      for (long j = 0; j < nv_; ++j) wm(i, j) = w.f()[i * nv_ + j];
    std::unique_ptr<RowEvaluator> evaluator;
    if (scene) {
      evaluator = std::make_unique<SceneRows>(source, rows, margin);
      release_ = true;
    } else {
      evaluator = std::make_unique<CallbackRows>(source, static_cast<std::size_t>(n));
    }
    AdvanceRules rules{share, growth, max_share, resolution};
    if (!(share > 0.0 && growth >= 1.0 && max_share >= share && resolution > 0.0))
      raise(PyExc_ValueError, "need share > 0, growth >= 1, max_share >= share, resolution > 0");
    advancer_ = std::make_unique<Advancer>(std::move(evaluator), std::move(wm), rules,
                                           static_cast<std::size_t>(std::max(cache_size, 1L)));
  }

  long evaluations() const { return advancer_->evaluations(); }
  std::size_t n_rows() const { return advancer_->n_rows(); }

  bp::tuple advance(const bp::object& coef, const bp::object& breaks, const bp::object& speed,
                    const bp::object& seeds, long cap) {
    CurveArrays arrays(coef, breaks, nq_);
    const Curve curve = arrays.curve(nq_);
    Array sp(speed, "speed", 'd', curve.pieces * nv_, false);
    Array sd(seeds, "seeds", 'd', -1, false);
    std::vector<double> s(sd.f(), sd.f() + sd.size());
    AdvanceOutcome out;
    {
      NoGil unlocked(release_);
      out = advancer_->advance(curve, sp.f(), std::move(s), cap);
    }
    return outcome(out);
  }

  bp::tuple probe(const bp::object& coef, const bp::object& breaks, const bp::object& params,
                  double clearance) {
    CurveArrays arrays(coef, breaks, nq_);
    const Curve curve = arrays.curve(nq_);
    Array ps(params, "params", 'd', -1, false);
    std::vector<double> p(ps.f(), ps.f() + ps.size());
    AdvanceOutcome out;
    {
      NoGil unlocked(release_);
      out = advancer_->probe(curve, p, clearance);
    }
    return outcome(out);
  }

  // h and d of the group's rows at q into h_out and d_out (n,).
  void evaluate(const bp::object& q, const bp::object& h_out, const bp::object& d_out) {
    Array qa(q, "q", 'd', nq_, false);
    const auto n = static_cast<Py_ssize_t>(advancer_->n_rows());
    Array h(h_out, "h", 'd', n, true);
    Array d(d_out, "d", 'd', n, true);
    const Eigen::VectorXd qv = Eigen::Map<const Eigen::VectorXd>(qa.f(), nq_);
    NoGil unlocked(release_);
    const auto& [hv, dv] = advancer_->values(qv);
    for (Py_ssize_t i = 0; i < n; ++i) h.f()[i] = hv[i], d.f()[i] = dv[i];
  }

 private:
  static bp::tuple outcome(const AdvanceOutcome& o) {
    return bp::make_tuple(o.clear, o.parameter, o.certified, o.row, o.distance, o.min_distance,
                          o.evaluations, o.capped);
  }

  std::unique_ptr<Advancer> advancer_;
  long nv_ = 0, nq_ = 0;
  bool release_ = false;
};

}  // namespace

BOOST_PYTHON_MODULE(_advance) {
  bp::class_<PyAdvancer, boost::noncopyable>(
      "Advancer", "Conservative advancement of one row group along piecewise cubic curves.",
      bp::init<bp::object, bp::object, bp::object, long, double, double, double, double, double,
               long>(bp::args("self", "source", "rows", "weights", "nq", "margin", "share",
                              "growth", "max_share", "resolution", "cache_size")))
      .add_property("evaluations", &PyAdvancer::evaluations)
      .add_property("n_rows", &PyAdvancer::n_rows)
      .def("advance", &PyAdvancer::advance,
           bp::args("self", "coef", "breaks", "speed", "seeds", "max_evaluations"),
           "(clear, parameter, certified, row, distance, min_distance, evaluations, capped).")
      .def("probe", &PyAdvancer::probe, bp::args("self", "coef", "breaks", "params", "clearance"),
           "The first probe whose smallest h is <= clearance: the outcome of advance.")
      .def("evaluate", &PyAdvancer::evaluate, bp::args("self", "q", "h", "d"),
           "h and d of the group's rows at q (cached).");
}
