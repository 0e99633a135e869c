// RRT-Connect in a box of joint space, and certified shortcuts, over a SampleScene
// (include/armplan/sampling.hpp): every state and motion of the search and every shortcut is
// checked by the scene's compiled checks, with no Python in the loop (rrt._sampling).
//
// The search grows two trees, from the start and from the goal configurations: a uniform
// sample in the box, the nearest node of one tree (brute force, Euclidean), a step of at most
// `range` toward it (state check, then certified motion check), then the other tree is grown
// toward the new node until it reaches it (connected) or is trapped; the trees swap roles after
// each sample. Before sampling, each goal is tried by one straight motion from the start. The
// random numbers come from a xoshiro256** generator seeded by splitmix64 with the caller's
// seed, so the same seed gives the same path whatever the machine, unless the time limit or a
// cancel ends the search first.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <vector>

#include <Eigen/Core>

#include "armplan/sampling.hpp"

namespace armplan_native {

// xoshiro256** (Blackman and Vigna), seeded with splitmix64.
class Random {
 public:
  explicit Random(std::uint64_t seed) {
    for (std::uint64_t& word : s_) {
      seed += 0x9e3779b97f4a7c15ULL;
      std::uint64_t z = seed;
      z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
      z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
      word = z ^ (z >> 31);
    }
  }

  std::uint64_t next() {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  // Uniform in [0, 1).
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }

  // Uniform integer in [0, n), n > 0.
  std::size_t below(std::size_t n) { return static_cast<std::size_t>(uniform() * n) % n; }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t s_[4];
};

enum class SearchEnd { kConnected, kTimedOut, kCancelled, kInvalidStart, kInvalidGoal };

struct SearchOutcome {
  SearchEnd end = SearchEnd::kTimedOut;
  std::vector<Eigen::VectorXd> path;  // start to goal, the tree nodes joined
  long goal = -1;                     // index of the goal reached
  long iterations = 0;                // samples drawn
  long nodes = 0;                     // nodes of both trees
  double seconds = 0.0;
};

// Stops a search: a deadline and a caller's flag (non-zero once set), read once per sample.
struct Stop {
  std::chrono::steady_clock::time_point deadline;
  const volatile long long* cancel = nullptr;
  bool cancelled() const { return cancel != nullptr && *cancel != 0; }
  bool late() const { return std::chrono::steady_clock::now() >= deadline; }
};

// A tree's nodes, with a k-d tree over all but its newest nodes for the nearest-node queries:
// the k-d tree is rebuilt when the nodes added since exceed a quarter of those it holds (and
// kRebuild), and the newest are scanned one by one. The answer is the nearest node (ties: the
// first found), as a scan of every node would give it.
class Tree {
 public:
  static constexpr long kRebuild = 64;  // nodes scanned one by one before any k-d tree
  explicit Tree(long nq) : nq_(nq) {}
  long size() const { return static_cast<long>(parent_.size()); }
  Eigen::Map<const Eigen::VectorXd> at(long k) const {
    return Eigen::Map<const Eigen::VectorXd>(q_.data() + k * nq_, nq_);
  }
  long parent(long k) const { return parent_[static_cast<std::size_t>(k)]; }
  long root(long k) const {
    while (parent(k) >= 0) k = parent(k);
    return k;
  }
  long add(const Eigen::VectorXd& q, long parent) {
    q_.insert(q_.end(), q.data(), q.data() + nq_);
    parent_.push_back(parent);
    const long tail = size() - indexed_;
    if (tail > std::max(kRebuild, indexed_ / 4)) rebuild();
    return size() - 1;
  }
  // The nearest node (Euclidean).
  long nearest(const Eigen::VectorXd& q) const {
    Best best;
    if (indexed_ > 0) search(0, q.data(), best);
    for (long k = indexed_; k < size(); ++k) visit(k, q.data(), best);
    return best.node;
  }
  // The nodes from the root to k.
  std::vector<Eigen::VectorXd> branch(long k) const {
    std::vector<Eigen::VectorXd> out;
    for (; k >= 0; k = parent(k)) out.emplace_back(at(k));
    return {out.rbegin(), out.rend()};
  }

 private:
  struct Best {
    long node = 0;
    double distance = std::numeric_limits<double>::infinity();  // squared
  };
  struct Split {  // a k-d tree node over order_[first, last): split at order_[mid]'s value
    long first, last, mid;
    int axis;
    double value;
    long low = -1, high = -1;  // children (indices into splits_), -1 for a leaf
  };
  static constexpr long kLeaf = 8;

  void visit(long k, const double* q, Best& best) const {
    const double* x = q_.data() + k * nq_;
    double d = 0.0;
    for (long j = 0; j < nq_; ++j) {
      const double e = x[j] - q[j];
      d += e * e;
    }
    if (d < best.distance || (d == best.distance && k < best.node)) best = {k, d};
  }

  void rebuild() {
    indexed_ = size();
    order_.resize(static_cast<std::size_t>(indexed_));
    std::iota(order_.begin(), order_.end(), 0L);
    splits_.clear();
    build(0, indexed_);
  }

  long build(long first, long last) {
    const long self = static_cast<long>(splits_.size());
    splits_.push_back({first, last, first, 0, 0.0});
    if (last - first <= kLeaf) return self;
    // Split on the widest axis at the median.
    int axis = 0;
    double widest = -1.0;
    for (int j = 0; j < nq_; ++j) {
      double lo = std::numeric_limits<double>::infinity(), hi = -lo;
      for (long i = first; i < last; ++i) {
        const double v = q_[static_cast<std::size_t>(order_[i] * nq_ + j)];
        lo = std::min(lo, v), hi = std::max(hi, v);
      }
      if (hi - lo > widest) widest = hi - lo, axis = j;
    }
    const long mid = first + (last - first) / 2;
    std::nth_element(order_.begin() + first, order_.begin() + mid, order_.begin() + last,
                     [&](long a, long b) {
                       const double va = q_[static_cast<std::size_t>(a * nq_ + axis)];
                       const double vb = q_[static_cast<std::size_t>(b * nq_ + axis)];
                       return va < vb || (va == vb && a < b);
                     });
    const double value = q_[static_cast<std::size_t>(order_[mid] * nq_ + axis)];
    const long low = build(first, mid);
    const long high = build(mid, last);
    Split& split = splits_[static_cast<std::size_t>(self)];
    split.mid = mid, split.axis = axis, split.value = value, split.low = low, split.high = high;
    return self;
  }

  void search(long node, const double* q, Best& best) const {
    const Split& split = splits_[static_cast<std::size_t>(node)];
    if (split.low < 0) {
      for (long i = split.first; i < split.last; ++i) visit(order_[i], q, best);
      return;
    }
    const double gap = q[split.axis] - split.value;
    const long near = gap < 0.0 ? split.low : split.high;
    const long far = gap < 0.0 ? split.high : split.low;
    search(near, q, best);
    if (gap * gap <= best.distance) search(far, q, best);
  }

  long nq_;
  std::vector<double> q_;
  std::vector<long> parent_;
  long indexed_ = 0;         // nodes the k-d tree holds (the first ones)
  std::vector<long> order_;  // those nodes, ordered by the k-d tree
  std::vector<Split> splits_;
};

class RrtConnect {
 public:
  RrtConnect(SampleScene& scene, double range, std::uint64_t seed)
      : scene_(scene), range_(range), random_(seed) {}

  SearchOutcome run(const Eigen::VectorXd& start, const std::vector<Eigen::VectorXd>& goals,
                    const Stop& stop) {
    const auto began = std::chrono::steady_clock::now();
    SearchOutcome out;
    auto finish = [&](SearchEnd end) {
      out.end = end;
      out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count();
      return out;
    };
    const long nq = scene_.nq();
    Tree from_start(nq), from_goal(nq);
    if (!scene_.valid(start)) return finish(SearchEnd::kInvalidStart);
    from_start.add(start, -1);
    std::vector<long> goal_of;  // goal index of each root of the goal tree
    for (std::size_t g = 0; g < goals.size(); ++g) {
      if (!scene_.valid(goals[g])) continue;
      from_goal.add(goals[g], -1);
      goal_of.push_back(static_cast<long>(g));
    }
    if (!from_goal.size()) return finish(SearchEnd::kInvalidGoal);
    for (long k = 0; k < from_goal.size(); ++k) {
      if (!scene_.motion(start, from_goal.at(k)).clear) continue;
      out.path = {start, from_goal.at(k)};
      out.goal = goal_of[static_cast<std::size_t>(k)];
      out.nodes = from_start.size() + from_goal.size();
      return finish(SearchEnd::kConnected);
    }
    Tree* grow = &from_start;
    Tree* other = &from_goal;
    const Eigen::VectorXd& lower = scene_.lower();
    const Eigen::VectorXd& upper = scene_.upper();
    Eigen::VectorXd sample(nq);
    while (true) {
      if (stop.cancelled()) return finish(SearchEnd::kCancelled);
      if (stop.late()) return finish(SearchEnd::kTimedOut);
      ++out.iterations;
      for (long j = 0; j < nq; ++j)
        sample[j] = lower[j] + random_.uniform() * (upper[j] - lower[j]);
      long added = -1;
      if (extend(*grow, sample, added) != Extension::kTrapped) {
        const Eigen::VectorXd target = grow->at(added);
        long reached = -1;
        Extension step = Extension::kAdvanced;
        while (step == Extension::kAdvanced) step = extend(*other, target, reached);
        if (step == Extension::kReached) {
          const bool forward = grow == &from_start;
          const long in_start = forward ? added : reached;
          const long in_goal = forward ? reached : added;
          out.path = from_start.branch(in_start);
          std::vector<Eigen::VectorXd> tail = from_goal.branch(in_goal);
          // The meeting node is in both branches: once.
          for (auto it = tail.rbegin() + 1; it != tail.rend(); ++it) out.path.push_back(*it);
          out.goal = goal_of[static_cast<std::size_t>(from_goal.root(in_goal))];
          out.nodes = from_start.size() + from_goal.size();
          return finish(SearchEnd::kConnected);
        }
      }
      std::swap(grow, other);
      out.nodes = from_start.size() + from_goal.size();
    }
  }

 private:
  enum class Extension { kTrapped, kAdvanced, kReached };

  // One step of `tree` toward `target`: at most range_ from the nearest node.
  Extension extend(Tree& tree, const Eigen::VectorXd& target, long& added) {
    const long near = tree.nearest(target);
    const Eigen::VectorXd from = tree.at(near);
    const Eigen::VectorXd delta = target - from;
    const double length = delta.norm();
    const bool reach = length <= range_;
    const Eigen::VectorXd to = reach ? target : Eigen::VectorXd(from + (range_ / length) * delta);
    if (!scene_.valid(to)) return Extension::kTrapped;
    if (!scene_.motion(from, to).clear) return Extension::kTrapped;
    added = tree.add(to, near);
    return reach ? Extension::kReached : Extension::kAdvanced;
  }

  SampleScene& scene_;
  double range_;
  Random random_;
};

// Length of a polyline in joint space (Euclidean) [rad].
inline double path_length(const std::vector<Eigen::VectorXd>& path) {
  double length = 0.0;
  for (std::size_t k = 1; k < path.size(); ++k) length += (path[k] - path[k - 1]).norm();
  return length;
}

// Certified shortcuts of a path whose own segments are certified: from each kept point, the
// farthest later point reachable by a certified straight motion (the last point first, then a
// bisection); then random shortcuts between two points picked uniformly along the path's
// length, each kept only when certified and shorter, until `attempts` were tried or `patience`
// in a row failed. Every segment of the result is a segment of the input, a part of one, or a
// certified motion.
inline std::vector<Eigen::VectorXd> shortcut(SampleScene& scene,
                                             std::vector<Eigen::VectorXd> path, long attempts,
                                             long patience, Random& random) {
  if (path.size() < 3) return path;
  std::vector<Eigen::VectorXd> out{path.front()};
  std::size_t k = 0;
  while (k + 1 < path.size()) {
    std::size_t reached = k + 1, lo = k + 1, hi = path.size();  // reached is certified
    std::size_t candidate = path.size() - 1;
    while (candidate > lo) {
      if (scene.motion(path[k], path[candidate]).clear) {
        reached = lo = candidate;
      } else {
        hi = candidate;
      }
      candidate = (lo + hi) / 2;
    }
    out.push_back(path[reached]);
    k = reached;
  }
  path = std::move(out);
  long failed = 0;
  std::vector<double> at;
  for (long a = 0; a < attempts && failed < patience && path.size() >= 3; ++a) {
    ++failed;
    at.assign(1, 0.0);
    for (std::size_t i = 1; i < path.size(); ++i)
      at.push_back(at.back() + (path[i] - path[i - 1]).norm());
    const double total = at.back();
    if (!(total > 0.0)) break;
    double u = random.uniform() * total, v = random.uniform() * total;
    if (u > v) std::swap(u, v);
    auto segment = [&](double s) {
      const auto it = std::upper_bound(at.begin(), at.end(), s);
      const auto i = static_cast<std::size_t>(std::max<std::ptrdiff_t>(it - at.begin() - 1, 0));
      return std::min<std::size_t>(i, path.size() - 2);
    };
    const std::size_t i = segment(u), j = segment(v);
    if (i == j) continue;  // on one segment: nothing to cut
    auto point = [&](std::size_t seg, double s) {
      const double len = at[seg + 1] - at[seg];
      const double t = len > 0.0 ? std::clamp((s - at[seg]) / len, 0.0, 1.0) : 0.0;
      return Eigen::VectorXd(path[seg] + t * (path[seg + 1] - path[seg]));
    };
    const Eigen::VectorXd pu = point(i, u), pv = point(j, v);
    const double before = (at[i + 1] - u) + (at[j] - at[i + 1]) + (v - at[j]);
    if (!((pv - pu).norm() < before - 1e-9)) continue;
    if (!scene.motion(pu, pv).clear) continue;
    std::vector<Eigen::VectorXd> next(path.begin(),
                                      path.begin() + static_cast<std::ptrdiff_t>(i) + 1);
    if ((pu - path[i]).norm() > 0.0) next.push_back(pu);
    if ((pv - path[j + 1]).norm() > 0.0) next.push_back(pv);
    next.insert(next.end(), path.begin() + static_cast<std::ptrdiff_t>(j) + 1, path.end());
    path = std::move(next);
    failed = 0;
  }
  return path;
}

}  // namespace armplan_native
