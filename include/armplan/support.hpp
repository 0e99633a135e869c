// Helpers shared by the compiled extensions (planners._native, robots._scene): Python errors, checked buffers, object references,
// and the Pinocchio model and data types that Python's pinocchio holds.
#pragma once

#include <Python.h>

#include <boost/python.hpp>

#include <string>

#include <pinocchio/multibody/fwd.hpp>

namespace armplan_native {

namespace bp = boost::python;

using Model = pinocchio::ModelTpl<double, 0, pinocchio::JointCollectionDefaultTpl>;
using Data = pinocchio::DataTpl<double, 0, pinocchio::JointCollectionDefaultTpl>;

[[noreturn]] inline void raise(PyObject* type, const std::string& message) {
  PyErr_SetString(type, message.c_str());
  bp::throw_error_already_set();
  throw 0;  // unreachable
}

// A C-contiguous buffer of 8-byte numbers (float64 'd' or int64 'l'/'q') seen through the
// buffer protocol, checked for its size (when size >= 0) and for being a 2-D array of `cols`
// columns (when cols > 0), so that rows can be read at multiples of `cols`.
class Array {
 public:
  Array(const bp::object& obj, const char* name, char kind, Py_ssize_t size, bool writable,
        Py_ssize_t cols = -1) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj.ptr(), &view_, flags) != 0) bp::throw_error_already_set();
    const std::string format = view_.format ? view_.format : "B";
    const bool ok_kind = kind == 'd' ? format == "d" : (format == "l" || format == "q");
    if (view_.itemsize != 8 || !ok_kind) {
      PyBuffer_Release(&view_);
      raise(PyExc_TypeError, std::string(name) + " must be a C-contiguous " +
                                 (kind == 'd' ? "float64" : "int64") + " array");
    }
    if (cols > 0 && (view_.ndim != 2 || view_.shape[1] != cols)) {
      std::string got = "(";
      for (int d = 0; d < view_.ndim; ++d)
        got += (d ? ", " : "") + std::to_string(view_.shape[d]);
      got += view_.ndim == 1 ? ",)" : ")";
      PyBuffer_Release(&view_);
      raise(PyExc_ValueError, std::string(name) + " must have shape (n, " + std::to_string(cols) +
                                  "), got " + got);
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

// The GIL released for this object's lifetime (when `release`), taken back when it ends.
class NoGil {
 public:
  explicit NoGil(bool release = true) : state_(release ? PyEval_SaveThread() : nullptr) {}
  NoGil(const NoGil&) = delete;
  NoGil& operator=(const NoGil&) = delete;
  ~NoGil() {
    if (state_ != nullptr) PyEval_RestoreThread(state_);
  }

 private:
  PyThreadState* state_;
};

template <class T>
T& extract_ref(const bp::object& obj, const char* name) {
  bp::extract<T&> got(obj);
  if (!got.check()) raise(PyExc_TypeError, std::string(name) + " has the wrong type");
  return got();
}

}  // namespace armplan_native
