// Conservative advancement of a group of barrier rows along a piecewise cubic joint-space curve
// (trajectories/checker.py says why it certifies): used by trajectories._advance.
//
// A curve is its pieces' coefficients, coef[c][k][j] for q_j(t) = ((c0 t + c1) t + c2) t + c3
// over piece k, t = u - breaks[k] (scipy's PPoly layout, shape (4, m, nq)), and a bound on each
// joint's speed |dq_j/du| over each piece, (m, nv). A row's motion bound per unit parameter is
// speed . weights[row]; between two evaluated points u < v with barrier values h(u), h(v) and
// motion bound M from u to v, the stretch is certified when h(u) + h(v) > M for every row.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace armplan_native {

// Barrier values h = d - margin and true distances d of a fixed set of rows at q.
class RowEvaluator {
 public:
  virtual ~RowEvaluator() = default;
  virtual std::size_t n_rows() const = 0;
  virtual void evaluate(const Eigen::VectorXd& q, Eigen::VectorXd& h, Eigen::VectorXd& d) = 0;
};

// The numbers of one advancement.
struct AdvanceRules {
  double share = 0.9;        // share of h(u) the first proposed step may use up
  double growth = 2.0;       // factor on the share after a step certified at once
  double max_share = 8.0;    // largest share
  double resolution = 1e-6;  // a point whose smallest h is below this is not certified [m]
};

// How one advancement (or probe) ended; row is the group's own row index, -1 when clear.
struct AdvanceOutcome {
  bool clear = true;
  double parameter = 0.0;
  double certified = 0.0;
  long row = -1;
  double distance = std::numeric_limits<double>::quiet_NaN();
  double min_distance = std::numeric_limits<double>::infinity();
  long evaluations = 0;
  bool capped = false;
};

// A piecewise cubic curve: coef (4, m, nq) row-major, breaks (m + 1).
struct Curve {
  const double* coef;
  const double* breaks;
  long pieces;
  long nq;

  long piece(double u) const {
    const double* at = std::upper_bound(breaks, breaks + pieces + 1, u);
    return std::clamp<long>(static_cast<long>(at - breaks) - 1, 0, pieces - 1);
  }

  void position(double u, Eigen::VectorXd& q) const {
    const long k = piece(u);
    const double t = u - breaks[k];
    const long stride = pieces * nq;
    const double* c0 = coef + k * nq;
    for (long j = 0; j < nq; ++j)
      q[j] = ((c0[j] * t + c0[stride + j]) * t + c0[2 * stride + j]) * t + c0[3 * stride + j];
  }
};

// The advancement of one row group; barrier values are kept per configuration (its bytes).
class Advancer {
 public:
  Advancer(std::unique_ptr<RowEvaluator> evaluator, Eigen::MatrixXd weights, AdvanceRules rules,
           std::size_t cache_size)
      : evaluator_(std::move(evaluator)),
        weights_(std::move(weights)),
        rules_(rules),
        cache_size_(cache_size) {}

  std::size_t n_rows() const { return evaluator_->n_rows(); }
  long evaluations() const { return evaluations_; }

  // h and d of the group's rows at q, from the cache or evaluated.
  const std::pair<Eigen::VectorXd, Eigen::VectorXd>& values(const Eigen::VectorXd& q) {
    std::string key(reinterpret_cast<const char*>(q.data()),
                    static_cast<std::size_t>(q.size()) * sizeof(double));
    auto hit = cache_.find(key);
    if (hit != cache_.end()) return hit->second;
    if (cache_.size() >= cache_size_) cache_.clear();
    ++evaluations_;
    const auto n = static_cast<Eigen::Index>(n_rows());
    std::pair<Eigen::VectorXd, Eigen::VectorXd> out{Eigen::VectorXd(n), Eigen::VectorXd(n)};
    evaluator_->evaluate(q, out.first, out.second);
    return cache_.emplace(std::move(key), std::move(out)).first->second;
  }

  // The probes at params in order; stops at the first whose smallest h is <= clearance.
  AdvanceOutcome probe(const Curve& curve, const std::vector<double>& params, double clearance) {
    AdvanceOutcome out;
    const long began = evaluations_;
    Eigen::VectorXd q(curve.nq);
    for (double s : params) {
      curve.position(s, q);
      const auto& [h, d] = values(q);
      if (!h.size()) continue;
      Eigen::Index row = 0;
      const double lowest = h.minCoeff(&row);
      out.min_distance = std::min(out.min_distance, d.minCoeff());
      if (!(lowest > clearance)) {
        out.clear = false;
        out.parameter = s;
        out.row = static_cast<long>(row);
        out.distance = d[row];
        break;
      }
    }
    out.evaluations = evaluations_ - began;
    return out;
  }

  // Conservative advancement over the whole curve; seeds are evaluated on the way.
  AdvanceOutcome advance(const Curve& curve, const double* speed, std::vector<double> seeds,
                         long cap) {
    const long m = curve.pieces, k_rows = static_cast<long>(n_rows());
    const long began = evaluations_;
    // rates (m, k): each row's motion bound per unit parameter; travel (m + 1, k) from the start.
    const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
        speeds(speed, m, weights_.cols());
    const Eigen::MatrixXd rates = speeds * weights_.transpose();
    Eigen::MatrixXd travel = Eigen::MatrixXd::Zero(m + 1, k_rows);
    for (long k = 0; k < m; ++k)
      travel.row(k + 1) = travel.row(k) + (curve.breaks[k + 1] - curve.breaks[k]) * rates.row(k);
    const double start = curve.breaks[0], end = curve.breaks[m];
    const long last = m - 1;

    struct Point {
      double s;
      Eigen::VectorXd h, d, at;
      long k;
    };
    Eigen::VectorXd q(curve.nq);
    auto point = [&](double s) {
      curve.position(s, q);
      const auto& [h, d] = values(q);
      const long k = curve.piece(s);
      Eigen::VectorXd at = travel.row(k).transpose() + (s - curve.breaks[k]) * rates.row(k).transpose();
      return Point{s, h, d, std::move(at), k};
    };
    auto passes = [&](long k, const Eigen::VectorXd& target) {
      return ((travel.row(k + 1).transpose() - target).array() > 0.0).any();
    };
    // The farthest v >= u whose motion bound from u stays within allow.
    auto ahead = [&](const Point& p, const Eigen::VectorXd& allow) {
      const Eigen::VectorXd target = p.at + allow;
      long k = p.k;
      if (!passes(k, target)) {
        long lo = k + 1, step = 1, hi;
        while (true) {
          hi = lo + step - 1;
          if (hi >= last) {
            hi = last;
            if (lo > hi || !passes(hi, target)) return end;
            break;
          }
          if (passes(hi, target)) break;
          lo = hi + 1, step *= 2;
        }
        while (lo < hi) {
          const long mid = (lo + hi) / 2;
          if (passes(mid, target)) hi = mid;
          else lo = mid + 1;
        }
        k = lo;
      }
      const bool same = k == p.k;
      double du = std::numeric_limits<double>::infinity();
      for (long r = 0; r < k_rows; ++r) {
        const double rate = rates(k, r);
        if (rate > 0.0) du = std::min(du, (target[r] - (same ? p.at[r] : travel(k, r))) / rate);
      }
      const double first = same ? p.s : curve.breaks[k];
      return std::min(curve.breaks[k + 1], first + std::max(du, 0.0));
    };
    AdvanceOutcome out;
    auto fail = [&](double u, double certified, long row, double d, bool capped = false) {
      out.clear = false;
      out.parameter = u;
      out.certified = certified;
      out.row = row;
      out.distance = d;
      out.capped = capped;
      out.min_distance = std::min(out.min_distance, d);
      out.evaluations = evaluations_ - began;
      return out;
    };
    auto lowest = [](const Eigen::VectorXd& h) {
      Eigen::Index row = 0;
      h.minCoeff(&row);
      return static_cast<long>(row);
    };
    auto certifiable = [&](const Eigen::VectorXd& h, long row) {
      return std::isfinite(h[row]) && h[row] >= rules_.resolution;
    };

    Point u = point(start);
    if (!k_rows) {
      out.parameter = out.certified = end;
      return out;
    }
    out.min_distance = u.d.minCoeff();
    long row = lowest(u.h);
    if (!certifiable(u.h, row)) return fail(u.s, u.s, row, u.d[row]);
    std::sort(seeds.begin(), seeds.end());
    seeds.erase(std::unique(seeds.begin(), seeds.end()), seeds.end());
    std::vector<Point> pending;
    for (auto it = seeds.rbegin(); it != seeds.rend(); ++it)
      if (start < *it && *it < end) pending.push_back(point(*it));
    double share = rules_.share;
    while (u.s < end) {
      const bool fresh = pending.empty();
      if (fresh) {
        const double v = ahead(u, share * u.h);
        if (!(v > u.s)) return fail(u.s, u.s, row, u.d[row]);  // no progress in floating point
        pending.push_back(point(v));
      }
      const Point& v = pending.back();
      out.min_distance = std::min(out.min_distance, v.d.minCoeff());
      const long row_v = lowest(v.h);
      if (!certifiable(v.h, row_v)) return fail(v.s, u.s, row_v, v.d[row_v]);
      if (((u.h + v.h - (v.at - u.at)).array() > 0.0).all()) {
        u = v;
        pending.pop_back();
        row = row_v;
        if (fresh) share = std::min(share * rules_.growth, rules_.max_share);
        continue;
      }
      if (evaluations_ - began >= cap) return fail(u.s, u.s, row, u.d[row], true);
      share = std::max(share / 2.0, rules_.share / 4.0);
      const double mid = 0.5 * (u.s + v.s);
      if (!(u.s < mid && mid < v.s)) return fail(u.s, u.s, row, u.d[row]);
      pending.push_back(point(mid));
    }
    out.parameter = out.certified = end;
    out.evaluations = evaluations_ - began;
    return out;
  }

 private:
  std::unique_ptr<RowEvaluator> evaluator_;
  Eigen::MatrixXd weights_;  // (k, nv)
  AdvanceRules rules_;
  std::size_t cache_size_;
  std::unordered_map<std::string, std::pair<Eigen::VectorXd, Eigen::VectorXd>> cache_;
  long evaluations_ = 0;
};

}  // namespace armplan_native
