// The CLF-CBF QP's one OSQP solve scheme (described by planners/osqp_backend.py: SolveScheme
// and QpPattern), used by the Python loop (planners._native.OsqpQp) and the compiled loops.
//
// A problem is set up once per plan and updated at every step. Rows without a finite bound
// (barrier rows outside their influence) are left out of what OSQP sees: it solves the same
// problem on the rows that constrain it, a far smaller system in a cluttered scene; when the
// set of such rows changes, the problem is set up again, warm started from the last solution.
// A step whose rows all constrain it is solved as it always was. Each step is solved loosely
// (scheme.fast_eps) and polished; the polished point is kept only when OSQP reports the polish
// successful with primal and dual residuals <= scheme.exact_residual. Otherwise the step is
// solved again, warm started, with each of scheme.retry_eps, and if none is exact by a fresh
// problem with scheme.tight_eps. OSQP's C API is read from the library the osqp Python package
// has loaded.
#pragma once

#include <dlfcn.h>

#include <boost/python.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "armplan/support.hpp"
#include "osqp_api_types.h"

namespace armplan_native {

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
  using WarmStart = OSQPInt (*)(OSQPSolver*, const OSQPFloat*, const OSQPFloat*);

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
    warm_start = symbol<WarmStart>(handle, "osqp_warm_start");
    const std::string version = symbol<Version>(handle, "osqp_version")();
    dlclose(handle);  // the osqp package keeps the library loaded
    if (version.rfind("1.", 0) != 0)
      raise(PyExc_RuntimeError, "the compiled QP solver reads OSQP 1.x, found " + version);
  }

  // The API of the library at `library`, read once per library.
  static const OsqpApi& of(const std::string& library) {
    static std::map<std::string, OsqpApi> loaded;
    auto found = loaded.find(library);
    if (found == loaded.end()) found = loaded.emplace(library, OsqpApi(library)).first;
    return found->second;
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
  WarmStart warm_start;
};

// How one solve ended.
struct QpOutcome {
  bool found = false;     // OSQP reports the problem solved
  bool exact = false;     // the first, loose solve's polished point was accepted
  bool invalid = false;   // data OSQP would reject (non-finite, l > u): not passed on
  int iterations = 0;     // ADMM iterations of every solve of the step
  std::string status;     // OSQP's status text, or why the data or OSQP failed
};

// One OSQP problem of a fixed pattern, updated in place at every step, with the solve scheme.
class OsqpQp {
 public:
  // pattern: a planners.osqp_backend.QpPattern (cost, indices, indptr, shape); scheme: a
  // planners.osqp_backend.SolveScheme; osqp: its library path and OSQP_INFTY.
  OsqpQp(const bp::object& pattern, const bp::object& scheme)
      : api_(OsqpApi::of(bp::extract<std::string>(scheme.attr("library"))())),
        infinity_(bp::extract<double>(scheme.attr("infinity"))()),
        exact_residual_(bp::extract<double>(scheme.attr("exact_residual"))()) {
    const bp::object shape = pattern.attr("shape");
    rows_ = bp::extract<OSQPInt>(shape[0])();
    cols_ = bp::extract<OSQPInt>(shape[1])();
    Array cost(pattern.attr("cost"), "pattern.cost", 'd', cols_, false);
    cost_.assign(cost.f(), cost.f() + cols_);
    linear_.assign(cols_, 0.0);
    for (OSQPInt j = 0; j <= cols_; ++j) p_pointers_.push_back(j);
    for (OSQPInt j = 0; j < cols_; ++j) p_indices_.push_back(j);
    Array indices(pattern.attr("indices"), "pattern.indices", 'i', -1, false);
    Array indptr(pattern.attr("indptr"), "pattern.indptr", 'i', cols_ + 1, false);
    a_indices_.assign(indices.i(), indices.i() + indices.size());
    a_pointers_.assign(indptr.i(), indptr.i() + cols_ + 1);
    if (a_pointers_.front() != 0 || a_pointers_.back() != static_cast<OSQPInt>(a_indices_.size()))
      raise(PyExc_ValueError, "pattern.indptr does not match pattern.indices");
    for (const OSQPInt i : a_indices_)
      if (i < 0 || i >= rows_) raise(PyExc_ValueError, "pattern.indices has a row out of range");
    lower_.assign(rows_, 0.0);
    upper_.assign(rows_, 0.0);
    dual_.assign(rows_, 0.0);
    const int max_iter = bp::extract<int>(scheme.attr("max_iter"))();
    const int check = bp::extract<int>(scheme.attr("check_termination"))();
    const int scaling = bp::extract<int>(scheme.attr("scaling"))();
    auto settings = [&](double eps, bool loose) {
      OSQPSettings s;
      api_.defaults(&s);
      s.verbose = 0;
      s.eps_abs = eps;
      s.eps_rel = eps;
      s.polishing = 1;
      s.warm_starting = 1;
      s.max_iter = max_iter;
      s.scaling = scaling;
      if (loose) s.check_termination = check;
      return s;
    };
    fast_ = settings(bp::extract<double>(scheme.attr("fast_eps"))(), true);
    const bp::object retry = scheme.attr("retry_eps");
    for (Py_ssize_t i = 0; i < bp::len(retry); ++i)
      retries_.push_back(settings(bp::extract<double>(retry[i])(), true));
    tight_ = settings(bp::extract<double>(scheme.attr("tight_eps"))(), false);
  }
  OsqpQp(const OsqpQp&) = delete;
  OsqpQp& operator=(const OsqpQp&) = delete;
  ~OsqpQp() {
    reset();
    Py_XDECREF(sink_);  // destroyed from Python, with the GIL held
  }

  OSQPInt rows() const { return rows_; }
  OSQPInt cols() const { return cols_; }
  std::size_t nnz() const { return a_indices_.size(); }

  // Position of entry (row, col) among the stored entries, or -1 when the pattern has none.
  std::ptrdiff_t position(OSQPInt row, OSQPInt col) const {
    for (OSQPInt k = a_pointers_[col]; k < a_pointers_[col + 1]; ++k)
      if (a_indices_[k] == row) return k;
    return -1;
  }

  // Solves the QP with entries a (nnz, column by column) and bounds lower, upper (rows,),
  // clipped to OSQP's infinity; the solution is x() when found.
  QpOutcome solve(const double* a, const double* lower, const double* upper) {
    QpOutcome out;
    for (OSQPInt i = 0; i < rows_; ++i) {
      lower_[i] = std::max(lower[i], -infinity_);
      upper_[i] = std::min(upper[i], infinity_);
      if (!(lower_[i] <= upper_[i])) out.invalid = true;
    }
    for (std::size_t k = 0; k < a_indices_.size(); ++k)
      if (!std::isfinite(a[k])) out.invalid = true;
    if (out.invalid) {
      out.status = "invalid data";
      return out;
    }
    const bool changed = compact(a);
    const double* values = values_.data();
    if (solver_ == nullptr || changed) {
      // A problem set up again because its rows changed starts from the last one's step
      // size rho (as adapted) and its solution.
      OSQPSettings first = fast_;
      if (solver_ != nullptr) first.rho = solver_->settings->rho;
      if (!fresh(values, first)) return failed(out, "OSQP error: setup failed");
      if (changed && !x_.empty()) {  // the last solution, its duals on the rows kept
        std::vector<OSQPFloat> y(rows_kept_.size());
        for (std::size_t i = 0; i < rows_kept_.size(); ++i) y[i] = dual_[rows_kept_[i]];
        api_.warm_start(solver_, x_.data(), y.data());
      }
    } else if (api_.update_vec(solver_, nullptr, kept_lower_.data(), kept_upper_.data()) != 0 ||
               api_.update_mat(solver_, nullptr, nullptr, 0, values, nullptr,
                               static_cast<OSQPInt>(values_.size())) != 0) {
      reset();
      return failed(out, "OSQP error: OSQP rejected the updated data");
    }
    run();
    out.iterations = solver_->info->iter;
    out.exact = exact();
    bool kept = false;  // a solved (not polished) retry's point, kept in case all else fails
    if (!out.exact) {
      bool found = false;
      for (const OSQPSettings& s : retries_) {
        api_.update_settings(solver_, &s);
        run();
        out.iterations += solver_->info->iter;
        if ((found = exact())) break;
        if (solver_->info->status_val == OSQP_SOLVED) {
          keep(kept_);
          kept = true;
        }
      }
      if (!found) {
        // a cold solve of a fresh problem, which also replaces the warm-start state
        if (!fresh(values, tight_)) return failed(out, "OSQP error: setup failed");
        run();
        out.iterations += solver_->info->iter;
      }
      api_.update_settings(solver_, &fast_);
    }
    out.status = solver_->info->status;
    out.found = solver_->info->status_val == OSQP_SOLVED;
    if (out.found) {
      keep(x_);
      std::fill(dual_.begin(), dual_.end(), 0.0);
      for (std::size_t i = 0; i < rows_kept_.size(); ++i)
        dual_[rows_kept_[i]] = solver_->solution->y[i];
    } else if (kept) {
      // the tight solve failed (e.g. its iteration cap on a degenerate active set, rows
      // of near-equal gradients): the last solved retry's point, within its tolerance
      x_ = kept_;
      out.found = true;
      out.status = "solved (retry)";
    }
    return out;
  }

  const double* x() const { return x_.data(); }

 private:
  // One OSQP solve with the GIL held and sys.stdout pointed at a sink: OSQP prints some
  // notices (that a polish found no active set, which our scheme then handles) through
  // PySys_WriteStdout whatever its verbose setting; that needs the GIL (the compiled loops
  // call this with it released) and must not reach a user's terminal. No other Python thread
  // runs while the GIL is held, so none sees the swapped stdout.
  void run() {
    const bool held = PyGILState_Check() != 0;
    PyGILState_STATE state{};
    if (!held) state = PyGILState_Ensure();
    PyObject* out = PySys_GetObject("stdout");  // borrowed
    Py_XINCREF(out);
    const bool swapped = sink_ != nullptr && PySys_SetObject("stdout", sink_) == 0;
    api_.solve(solver_);
    if (swapped) PySys_SetObject("stdout", out);
    Py_XDECREF(out);
    if (!held) PyGILState_Release(state);
  }

  // A Python object whose write() discards what OSQP prints: an instance of a class made once.
  static PyObject* make_sink() {
    PyObject* globals = PyDict_New();
    if (globals == nullptr) return nullptr;
    PyDict_SetItemString(globals, "__builtins__", PyEval_GetBuiltins());
    PyObject* done = PyRun_String(
        "class OsqpNotices:\n"
        "    def write(self, text):\n"
        "        return len(text)\n"
        "    def flush(self):\n"
        "        pass\n"
        "sink = OsqpNotices()\n",
        Py_file_input, globals, globals);
    PyObject* sink = done != nullptr ? PyDict_GetItemString(globals, "sink") : nullptr;
    Py_XINCREF(sink);
    Py_XDECREF(done);
    Py_DECREF(globals);
    if (sink == nullptr) PyErr_Clear();
    return sink;
  }

  static QpOutcome failed(QpOutcome out, const char* why) {
    out.status = why;
    return out;
  }

  void keep(std::vector<double>& to) const {
    const double* x = solver_->solution->x;
    to.assign(x, x + cols_);
  }

  bool exact() const {
    const OSQPInfo* info = solver_->info;
    return info->status_val == OSQP_SOLVED && info->status_polish == 1 &&
           info->prim_res <= exact_residual_ && info->dual_res <= exact_residual_;
  }

  // The rows with a finite bound of this step, their entries (values_) and bounds; whether
  // the rows differ from the last step's (then the compact pattern is rebuilt).
  bool compact(const double* a) {
    rows_now_.clear();
    for (OSQPInt i = 0; i < rows_; ++i)
      if (lower_[i] > -infinity_ || upper_[i] < infinity_) rows_now_.push_back(i);
    if (rows_now_.empty()) rows_now_.push_back(0);  // OSQP needs a row
    const bool changed = rows_now_ != rows_kept_;
    if (changed) {
      rows_kept_ = rows_now_;
      std::vector<OSQPInt> index(static_cast<std::size_t>(rows_), -1);
      for (std::size_t i = 0; i < rows_kept_.size(); ++i) index[rows_kept_[i]] = static_cast<OSQPInt>(i);
      kept_indices_.clear();
      kept_pointers_.assign(1, 0);
      entries_.clear();
      for (OSQPInt j = 0; j < cols_; ++j) {
        for (OSQPInt k = a_pointers_[j]; k < a_pointers_[j + 1]; ++k) {
          const OSQPInt row = index[a_indices_[k]];
          if (row < 0) continue;
          kept_indices_.push_back(row);
          entries_.push_back(k);
        }
        kept_pointers_.push_back(static_cast<OSQPInt>(kept_indices_.size()));
      }
    }
    values_.resize(entries_.size());
    for (std::size_t k = 0; k < entries_.size(); ++k) values_[k] = a[entries_[k]];
    kept_lower_.resize(rows_kept_.size());
    kept_upper_.resize(rows_kept_.size());
    for (std::size_t i = 0; i < rows_kept_.size(); ++i) {
      kept_lower_[i] = lower_[rows_kept_[i]];
      kept_upper_[i] = upper_[rows_kept_[i]];
    }
    return changed;
  }

  bool fresh(const double* a, const OSQPSettings& settings) {
    reset();
    const auto m = static_cast<OSQPInt>(rows_kept_.size());
    OSQPCscMatrix p{cols_, cols_, p_pointers_.data(), p_indices_.data(), cost_.data(),
                    cols_, -1, 0};
    OSQPCscMatrix am{m, cols_, kept_pointers_.data(), kept_indices_.data(),
                     const_cast<double*>(a), static_cast<OSQPInt>(kept_indices_.size()), -1, 0};
    if (api_.setup(&solver_, &p, linear_.data(), &am, kept_lower_.data(), kept_upper_.data(), m,
                   cols_, &settings) != 0) {
      reset();
      return false;
    }
    return true;
  }

  void reset() {
    if (solver_ != nullptr) api_.cleanup(solver_);
    solver_ = nullptr;
  }

  const OsqpApi& api_;
  double infinity_, exact_residual_;
  OSQPInt rows_ = 0, cols_ = 0;
  std::vector<OSQPFloat> cost_, linear_, lower_, upper_;
  std::vector<OSQPInt> p_pointers_, p_indices_, a_pointers_, a_indices_;
  // The rows OSQP sees (those with a finite bound), their pattern, the entry of the full
  // pattern behind each of theirs, this step's values and bounds, and every row's dual.
  std::vector<OSQPInt> rows_kept_, rows_now_, kept_pointers_, kept_indices_, entries_;
  std::vector<OSQPFloat> values_, kept_lower_, kept_upper_, dual_;
  OSQPSettings fast_{}, tight_{};
  std::vector<OSQPSettings> retries_;
  OSQPSolver* solver_ = nullptr;
  std::vector<double> x_, kept_;  // the solution returned, a solved retry's point
  PyObject* sink_ = make_sink();  // built with the GIL held (the constructor runs from Python)
};

}  // namespace armplan_native
