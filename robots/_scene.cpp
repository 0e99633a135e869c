// robots._scene: the per-step work of robots.BodyScene.distances (wrapped by robots/scene.py).
//
// BodyRows (include/armplan/body_rows.hpp) updates the geometry placements from the robot's
// data, runs coal on every collision pair (body against obstacle, then body against body),
// reads each pair's signed distance, witness points and normal, adds the enclosure rows and gives every row's d distance / d q from the joint
// Jacobians already in the data (computeJointJacobians, done by robots.Robot.kinematics). The
// objects are the Python ones (pinocchio Model, Data, GeometryModel, GeometryData), not copies.

#include <Python.h>

#include <boost/python.hpp>

#include "armplan/body_rows.hpp"
#include "armplan/support.hpp"

namespace bp = boost::python;

namespace {

using armplan_native::Array;
using armplan_native::BodyRows;

// Every row into dist (n,), p1, p2, normal (n, 3) and gradient (n, nv), n the scene's rows.
void compute(BodyRows& rows, const bp::object& dist_obj, const bp::object& p1_obj,
             const bp::object& p2_obj, const bp::object& normal_obj,
             const bp::object& gradient_obj) {
  const auto n = static_cast<Py_ssize_t>(rows.n_rows());
  Array dist(dist_obj, "dist", 'd', n, true);
  Array p1(p1_obj, "p1", 'd', 3 * n, true, 3);
  Array p2(p2_obj, "p2", 'd', 3 * n, true, 3);
  Array normal(normal_obj, "normal", 'd', 3 * n, true, 3);
  Array gradient(gradient_obj, "gradient", 'd', n * rows.nv(), true, rows.nv());
  rows.compute(dist.f(), p1.f(), p2.f(), normal.f(), gradient.f());
}

// The collision pairs (first[k], second[k]) added to a pinocchio GeometryModel, in order.
void add_pairs(const bp::object& model_obj, const bp::object& first_obj,
               const bp::object& second_obj) {
  auto& model = armplan_native::extract_ref<pinocchio::GeometryModel>(model_obj, "model");
  Array first(first_obj, "first", 'i', -1, false);
  Array second(second_obj, "second", 'i', first.size(), false);
  const auto n = static_cast<long long>(model.ngeoms);
  for (Py_ssize_t k = 0; k < first.size(); ++k) {
    const long long a = first.i()[k], b = second.i()[k];
    if (a < 0 || b < 0 || a >= n || b >= n || a == b)
      armplan_native::raise(PyExc_ValueError, "a pair must name two different geometries");
    model.addCollisionPair(pinocchio::CollisionPair(static_cast<std::size_t>(a),
                                                     static_cast<std::size_t>(b)));
  }
}

}  // namespace

BOOST_PYTHON_MODULE(_scene) {
  bp::def("add_pairs", &add_pairs, bp::args("model", "first", "second"),
          "Add the collision pairs (first[k], second[k]) to a GeometryModel, in order.");
  bp::class_<BodyRows, boost::noncopyable>(
      "BodyRows", "Every row of a robots.BodyScene, computed per step.",
      bp::init<bp::object>(bp::args("scene")))
      .add_property("n_rows", &BodyRows::n_rows)
      .def("compute", &compute, bp::args("self", "dist", "p1", "p2", "normal", "gradient"),
           "Every row's distance, witness points, normal and gradient at the data's "
           "configuration.");
}
