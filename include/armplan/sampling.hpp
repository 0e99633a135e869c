// Collision checking built for sampling (rrt._sampling): yes/no state checks that stop at the
// first contact, certified motion checks that compute distances only for the pairs that
// bounding volumes cannot clear, and the smallest distance by branch and bound over the same
// bounds.
//
// A scene is a robot's collision bodies (each on a joint, with its coal shape, a bounding sphere
// and the box of its local AABB), static obstacles (coal shapes, each with its world AABB and
// box), self pairs (two bodies) and enclosures (hollow spheres: the clearance R - max |x - c| of
// each body's farthest point). Rows are ordered as robots.BodyScene orders them: obstacle j's
// rows body by body (row j * n_bodies + i), then the self pairs, then enclosure e's rows body by
// body. Unchecked rows (allowed collisions) keep their index but are left out of every check:
// never in contact, never the nearest, and their distance reads the scene's unchecked distance.
//
// Broad phase: a row's distance is at least the gap between the body's bounding sphere and the
// obstacle's world AABB (or the other body's sphere), at least the gap between the obstacle and
// the nearest of the balls whose union holds the body (its shape cut into slabs), and at least
// the largest gap along the 15 separating axes of the two boxes; a row whose bound clears the
// threshold asked costs no coal query. Narrow phase: coal's collide with a security margin (GJK
// stops as soon as it proves the distance above it, no penetration search; it starts from the
// row's last direction) answers yes/no questions; coal's signed distance answers the
// smallest-distance query.
//
// A motion qa -> qb is certified in two stages, each coarse to fine so that a contact is found
// early. Probes: whole state checks at the midpoints of ever finer halvings, down to a spacing of
// probe_step in the largest joint change. Then row by row: a stretch [a, b] of a row is evaluated
// at its middle m; over the stretch the row's distance changes by at most its motion bound from
// m (the smaller of the static one, weights times |qb - qa|, and the travel of the body's balls
// about each joint's axis at q(m), see body_travel); the row is certified over the stretch when
// its distance at q(m) is above margin + resolution + that bound, else certified as far on either
// side of m as its distance allows, the rest of the stretch going on, first in first out. A row
// below margin + resolution at a midpoint is a contact, and a check that needs more than its
// evaluation cap is not certified.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numeric>
#include <tuple>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <coal/collision.h>
#include <coal/distance.h>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>

#include "armplan/bounds.hpp"

namespace armplan_native {

using SampleModel = pinocchio::ModelTpl<double, 0, pinocchio::JointCollectionDefaultTpl>;
using SampleData = pinocchio::DataTpl<double, 0, pinocchio::JointCollectionDefaultTpl>;
using GeometryPtr = std::shared_ptr<coal::CollisionGeometry>;

// Balls whose union holds a shape, in the shape's frame: the shape cut into up to `most` slabs
// across its longest direction, a ball around each slab's part. A convex mesh's part of a slab
// is the hull of its vertices in the slab and of its edges' crossings of the slab's planes; a
// box, capsule or cylinder's part lies within its cross-section's radius of the axis. Any other
// shape gets the ball around its local AABB.
inline std::vector<Ball> cover(const coal::CollisionGeometry& shape, int most) {
  std::vector<Ball> out;
  if (const auto* mesh = dynamic_cast<const coal::ConvexBase*>(&shape)) {
    const std::vector<coal::Vec3s>& v = *mesh->points;
    const auto n = static_cast<std::size_t>(mesh->num_points);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n; ++i) mean += v[i];
    mean /= static_cast<double>(n);
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < n; ++i) cov += (v[i] - mean) * (v[i] - mean).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    const Eigen::Vector3d axis = eig.eigenvectors().col(2);
    std::vector<double> t(n);
    double lo = std::numeric_limits<double>::infinity(), hi = -lo, width = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      t[i] = (v[i] - mean).dot(axis);
      lo = std::min(lo, t[i]), hi = std::max(hi, t[i]);
      width = std::max(width, ((v[i] - mean) - t[i] * axis).norm());
    }
    const int slabs = width > 0.0
                          ? std::clamp(static_cast<int>(std::ceil((hi - lo) / width)), 1, most)
                          : 1;
    for (int k = 0; k < slabs; ++k) {
      const double a = lo + (hi - lo) * k / slabs, b = lo + (hi - lo) * (k + 1) / slabs;
      std::vector<Eigen::Vector3d> part;
      for (std::size_t i = 0; i < n; ++i)
        if (a <= t[i] && t[i] <= b) part.push_back(v[i]);
      for (std::size_t i = 0; i < n; ++i) {
        const coal::ConvexBase::Neighbors& next = (*mesh->neighbors)[i];
        for (int e = 0; e < next.count(); ++e) {
          const std::size_t j = next[e];
          if (j <= i) continue;
          for (const double plane : {a, b})
            if ((t[i] - plane) * (t[j] - plane) < 0.0)
              part.push_back(v[i] + (plane - t[i]) / (t[j] - t[i]) * (v[j] - v[i]));
        }
      }
      if (!part.empty()) out.push_back(ball_around(part, 1e-12));
    }
    return out;
  }
  // An axis (unit, through the origin), its extent along it and the radius across it.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double half = 0.0, across = 0.0;
  if (const auto* box = dynamic_cast<const coal::Box*>(&shape)) {
    Eigen::Index longest = 0;
    box->halfSide.maxCoeff(&longest);
    axis = Eigen::Vector3d::Unit(longest);
    half = box->halfSide[longest];
    across = std::sqrt(box->halfSide.squaredNorm() - half * half);
  } else if (const auto* capsule = dynamic_cast<const coal::Capsule*>(&shape)) {
    half = capsule->halfLength + capsule->radius;
    across = capsule->radius;
  } else if (const auto* cylinder = dynamic_cast<const coal::Cylinder*>(&shape)) {
    half = cylinder->halfLength;
    across = cylinder->radius;
  } else if (const auto* sphere = dynamic_cast<const coal::Sphere*>(&shape)) {
    return {Ball{Eigen::Vector3d::Zero(), sphere->radius}};
  } else {
    const auto [c, half] = local_box(const_cast<coal::CollisionGeometry&>(shape));
    return {Ball{c, half.norm()}};
  }
  const int slabs =
      across > 0.0 ? std::clamp(static_cast<int>(std::ceil(2.0 * half / across)), 1, most) : 1;
  const double length = 2.0 * half / slabs;
  for (int k = 0; k < slabs; ++k) {
    const double mid = -half + (k + 0.5) * length;
    out.push_back({mid * axis, std::sqrt(across * across + 0.25 * length * length) + 1e-12});
  }
  return out;
}

// How far a point is from a shape, at most: the distance to a box, sphere, capsule or
// cylinder (0 inside), or to the box of any other shape's local AABB.
struct PointDistance {
  enum class Kind { kBox, kSphere, kCapsule, kCylinder } kind = Kind::kBox;
  Eigen::Vector3d half = Eigen::Vector3d::Zero();  // box: half extents
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // box: its center in the shape frame
  double radius = 0.0, length = 0.0;                  // sphere, capsule, cylinder; half-length

  static PointDistance of(const coal::CollisionGeometry& shape) {
    PointDistance out;
    if (const auto* box = dynamic_cast<const coal::Box*>(&shape)) {
      out.half = box->halfSide;
    } else if (const auto* sphere = dynamic_cast<const coal::Sphere*>(&shape)) {
      out.kind = Kind::kSphere, out.radius = sphere->radius;
    } else if (const auto* capsule = dynamic_cast<const coal::Capsule*>(&shape)) {
      out.kind = Kind::kCapsule, out.radius = capsule->radius, out.length = capsule->halfLength;
    } else if (const auto* cylinder = dynamic_cast<const coal::Cylinder*>(&shape)) {
      out.kind = Kind::kCylinder, out.radius = cylinder->radius, out.length = cylinder->halfLength;
    } else {
      std::tie(out.center, out.half) = local_box(const_cast<coal::CollisionGeometry&>(shape));
    }
    return out;
  }

  // p in the shape's frame.
  double operator()(const Eigen::Vector3d& p) const {
    switch (kind) {
      case Kind::kBox:
        return ((p - center).cwiseAbs() - half).cwiseMax(0.0).norm();
      case Kind::kSphere:
        return std::max(p.norm() - radius, 0.0);
      case Kind::kCapsule: {
        const double z = std::clamp(p.z(), -length, length);
        return std::max(Eigen::Vector3d(p.x(), p.y(), p.z() - z).norm() - radius, 0.0);
      }
      case Kind::kCylinder: {
        const double radial = std::max(std::hypot(p.x(), p.y()) - radius, 0.0);
        const double axial = std::max(std::abs(p.z()) - length, 0.0);
        return std::hypot(radial, axial);
      }
    }
    return 0.0;
  }
};

// A collision body of the robot, in its joint's frame.
struct SampleBody {
  pinocchio::JointIndex joint = 0;
  pinocchio::SE3 placement = pinocchio::SE3::Identity();  // shape frame in the joint frame
  GeometryPtr geometry;
  Eigen::Vector3d sphere_center = Eigen::Vector3d::Zero();  // joint frame
  double sphere_radius = 0.0;
  Eigen::Vector3d box_center = Eigen::Vector3d::Zero();  // shape frame (its local AABB)
  Eigen::Vector3d box_half = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> core;  // points whose swept hull encloses it (joint frame)
  double core_radius = 0.0;
  std::vector<Ball> balls;  // whose union holds it (joint frame)
};

// A static obstacle, in the world.
struct SampleObstacle {
  GeometryPtr geometry;
  coal::Transform3s tf;
  Eigen::Vector3d lo, hi;  // world AABB
  OrientedBox box;
  PointDistance distance;  // from a point in its frame
  pinocchio::SE3 inverse;  // world to its frame
};

// Where each body is at one configuration.
struct BodyPose {
  coal::Transform3s tf;
  Eigen::Vector3d sphere = Eigen::Vector3d::Zero();
  OrientedBox box;
  std::vector<Eigen::Vector3d> balls;  // centers in the world
};

enum class RowKind { kObstacle, kSelf, kEnclosure };

struct SampleRow {
  RowKind kind;
  int a;  // body
  int b;  // obstacle, second body or enclosure
};

// How a motion check ended.
struct MotionOutcome {
  bool clear = true;
  bool capped = false;
  double parameter = 1.0;  // where it stopped, s in [0, 1]
  long row = -1;           // the row found below the threshold, -1 when clear
  double distance = std::numeric_limits<double>::quiet_NaN();
  long evaluations = 0;
};

// The nearest row at one configuration.
struct Nearest {
  double distance = std::numeric_limits<double>::infinity();
  long row = -1;
};

// A sampling scene: the robot's bodies, obstacles, self pairs and enclosures, its own Pinocchio
// data, and the counters of what it checked.
class SampleScene {
 public:
  static constexpr int kMostBalls = 8;  // balls per body at most

  SampleScene(const SampleModel& model, std::vector<SampleBody> bodies,
              std::vector<SampleObstacle> obstacles,
              std::vector<std::pair<int, int>> self_pairs,
              std::vector<Eigen::Vector3d> enclosure_center,
              std::vector<double> enclosure_radius, Eigen::MatrixXd weights, double margin,
              double resolution, long max_evaluations, double probe_step,
              std::vector<long> unchecked = {}, double unchecked_distance = 0.0)
      : model_(model),
        data_(model),
        bodies_(std::move(bodies)),
        obstacles_(std::move(obstacles)),
        enclosure_center_(std::move(enclosure_center)),
        enclosure_radius_(std::move(enclosure_radius)),
        weights_(std::move(weights)),
        margin_(margin),
        resolution_(resolution),
        max_evaluations_(max_evaluations),
        probe_step_(probe_step),
        unchecked_distance_(unchecked_distance),
        poses_(bodies_.size()),
        lower_(model.lowerPositionLimit),
        upper_(model.upperPositionLimit) {
    const int nb = static_cast<int>(bodies_.size());
    for (SampleBody& body : bodies_) {
      body.balls.clear();
      for (const Ball& ball : cover(*body.geometry, kMostBalls))
        body.balls.push_back({body.placement.act(ball.center), ball.radius});
    }
    for (std::size_t b = 0; b < bodies_.size(); ++b) poses_[b].balls.resize(bodies_[b].balls.size());
    pose_stamp_.assign(bodies_.size(), -1);
    travel_stamp_.assign(bodies_.size(), -1);
    travel_.assign(bodies_.size(), 0.0);
    travel_half_.assign(bodies_.size(), 0.0);
    ball_stamp_.assign(bodies_.size(), -1);
    for (SampleObstacle& o : obstacles_) {
      o.distance = PointDistance::of(*o.geometry);
      o.inverse = pinocchio::SE3(o.tf.getRotation(), o.tf.getTranslation()).inverse();
    }
    for (int j = 0; j < static_cast<int>(obstacles_.size()); ++j)
      for (int i = 0; i < nb; ++i) rows_.push_back({RowKind::kObstacle, i, j});
    for (const auto& [a, b] : self_pairs) rows_.push_back({RowKind::kSelf, a, b});
    for (int e = 0; e < static_cast<int>(enclosure_radius_.size()); ++e)
      for (int i = 0; i < nb; ++i) rows_.push_back({RowKind::kEnclosure, i, e});
    collide_.reserve(rows_.size());
    distance_.reserve(rows_.size());
    for (const SampleRow& row : rows_) {
      const coal::CollisionGeometry* first = bodies_[static_cast<std::size_t>(row.a)].geometry.get();
      const coal::CollisionGeometry* second = nullptr;
      if (row.kind == RowKind::kObstacle)
        second = obstacles_[static_cast<std::size_t>(row.b)].geometry.get();
      else if (row.kind == RowKind::kSelf)
        second = bodies_[static_cast<std::size_t>(row.b)].geometry.get();
      if (second == nullptr) {
        collide_.emplace_back();
        distance_.emplace_back();
        continue;
      }
      collide_.push_back(std::make_unique<coal::ComputeCollision>(first, second));
      distance_.push_back(std::make_unique<coal::ComputeDistance>(first, second));
    }
    collision_request_ = coal::CollisionRequest(coal::NO_REQUEST, 1);
    collision_request_.gjk_tolerance = 1e-9;
    collision_request_.gjk_initial_guess = coal::GJKInitialGuess::CachedGuess;
    guess_.assign(rows_.size(), coal::Vec3s(1, 0, 0));
    distance_guess_.assign(rows_.size(), coal::Vec3s(1, 0, 0));
    distance_hint_.assign(rows_.size(), coal::support_func_guess_t::Zero());
    hint_.assign(rows_.size(), coal::support_func_guess_t::Zero());
    distance_request_.enable_signed_distance = true;
    distance_request_.gjk_tolerance = 1e-9;
    distance_request_.epa_tolerance = 1e-9;
    distance_request_.gjk_initial_guess = coal::GJKInitialGuess::CachedGuess;
    unchecked_.assign(rows_.size(), 0);
    for (const long r : unchecked)
      if (r >= 0 && r < static_cast<long>(rows_.size()))
        unchecked_[static_cast<std::size_t>(r)] = 1;
    for (int r = 0; r < static_cast<int>(rows_.size()); ++r)
      if (!unchecked_[static_cast<std::size_t>(r)]) order_.push_back(r);
    // Each joint's axis in its own frame (the angular part of its motion subspace; the linear
    // part for a prismatic joint) and each body's chain of joints, its own first.
    SampleData probe(model_);
    const Eigen::VectorXd q0 = pinocchio::neutral(model_);
    pinocchio::computeJointJacobians(model_, probe, q0);
    axis_.assign(static_cast<std::size_t>(model_.njoints), Eigen::Vector3d::Zero());
    prismatic_.assign(static_cast<std::size_t>(model_.njoints), 0);
    velocity_index_.assign(static_cast<std::size_t>(model_.njoints), 0);
    for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model_.njoints); ++j) {
      pinocchio::Data::Matrix6x jac = pinocchio::Data::Matrix6x::Zero(6, model_.nv);
      pinocchio::getJointJacobian(model_, probe, j, pinocchio::LOCAL, jac);
      const long v = model_.joints[j].idx_v();
      const Eigen::Vector3d linear = jac.col(v).head<3>(), angular = jac.col(v).tail<3>();
      const bool slides = angular.norm() < 1e-12;
      prismatic_[j] = slides ? 1 : 0;
      axis_[j] = (slides ? linear : angular).normalized();
      velocity_index_[j] = v;
    }
    for (const SampleBody& body : bodies_) {
      std::vector<pinocchio::JointIndex> chain;
      for (pinocchio::JointIndex j = body.joint; j > 0; j = model_.parents[j]) chain.push_back(j);
      chains_.push_back(std::move(chain));
    }
    for (const SampleRow& row : rows_) {
      pinocchio::JointIndex common = 0;
      if (row.kind == RowKind::kSelf) {
        const auto& ca = chains_[static_cast<std::size_t>(row.a)];
        const auto& cb = chains_[static_cast<std::size_t>(row.b)];
        for (const pinocchio::JointIndex j : ca)
          if (std::find(cb.begin(), cb.end(), j) != cb.end()) {
            common = j;
            break;
          }
      }
      common_.push_back(common);
    }
  }

  std::size_t n_rows() const { return rows_.size(); }
  std::size_t n_bodies() const { return bodies_.size(); }
  long nq() const { return model_.nq; }
  double margin() const { return margin_; }
  double resolution() const { return resolution_; }
  const SampleModel& model() const { return model_; }
  SampleData& data() { return data_; }
  const Eigen::VectorXd& lower() const { return lower_; }
  const Eigen::VectorXd& upper() const { return upper_; }

  long states() const { return states_; }
  long motions() const { return motions_; }
  long evaluations() const { return evaluations_; }
  long narrow() const { return narrow_; }
  long capped() const { return capped_; }
  void reset_counters() { states_ = motions_ = evaluations_ = narrow_ = capped_ = 0; }

  bool within_limits(const Eigen::VectorXd& q) const {
    for (Eigen::Index j = 0; j < q.size(); ++j)
      if (!(lower_[j] <= q[j] && q[j] <= upper_[j])) return false;
    return true;
  }

  // Whether q is inside the joint limits with every row's distance above margin + resolution
  // (the configurations a certified motion may start or end at); stops at the first contact.
  bool valid(const Eigen::VectorXd& q) {
    ++states_;
    if (!within_limits(q)) return false;
    place(q);
    double d = 0.0;
    return contact(d) < 0;
  }

  // Per row: a stretch [a, b] of the motion whose row is not certified yet.
  struct Stretch {
    int row;
    double a, b;
  };

  // Certified check of the straight motion qa -> qb (both inside the joint limits, which
  // bound the segment): probes first (see below), then row by row: a stretch of a row is evaluated at its middle, certified
  // as far on either side as the row's distance above margin + resolution allows over its
  // motion bound, and what is left on either side goes on, first in first out (coarse to fine
  // over every row, so that a contact is found early). A check that would evaluate more than
  // the scene's cap of configurations ends not certified.
  MotionOutcome motion(const Eigen::VectorXd& qa, const Eigen::VectorXd& qb) {
    ++motions_;
    MotionOutcome out;
    if (!within_limits(qa) || !within_limits(qb)) {
      out.clear = false;
      out.parameter = within_limits(qa) ? 1.0 : 0.0;
      return out;
    }
    const Eigen::VectorXd delta = qb - qa;
    const double floor = margin_ + resolution_;
    Eigen::VectorXd q(qa.size());
    // Probes: whole state checks at the midpoints of ever finer halvings, down to probe_step_
    // of the largest joint change (a contact is most often found by them, before any row's
    // certification).
    const double largest = delta.cwiseAbs().maxCoeff();
    const int depth = largest > probe_step_ ? static_cast<int>(std::ceil(std::log2(largest / probe_step_))) : 0;
    for (int level = 1; level <= depth; ++level) {
      const double parts = std::ldexp(1.0, level);
      for (double k = 1.0; k < parts; k += 2.0) {
        const double s = k / parts;
        q = qa + s * delta;
        place(q);
        ++out.evaluations;
        ++evaluations_;
        double d = 0.0;
        const int r = contact(d);
        if (r < 0) continue;
        out.clear = false;
        out.parameter = s;
        out.row = r;
        out.distance = d;
        return out;
      }
    }
    rates_ = weights_ * delta.cwiseAbs();  // per row, motion bound per unit s [m]
    double placed = std::numeric_limits<double>::quiet_NaN();
    stretches_.clear();
    for (const int r : order_) stretches_.push_back({r, 0.0, 1.0});
    for (std::size_t head = 0; head < stretches_.size(); ++head) {
      const Stretch item = stretches_[head];
      const double mid = 0.5 * (item.a + item.b), half = 0.5 * (item.b - item.a);
      if (mid != placed) {
        if (out.evaluations >= max_evaluations_) {
          out.clear = false;
          out.capped = true;
        ++capped_;
          ++capped_;
          out.parameter = item.a;
          return out;
        }
        q = qa + mid * delta;
        place(q);
        placed = mid;
        ++out.evaluations;
        ++evaluations_;
      }
      const int r = item.row;
      double rate = rates_[r];
      // The static bound first: a far row is cleared by its cheapest bounding volume.
      if (cheap_bound(r) > floor + rate * half) continue;
      if (half > 0.0) rate = std::min(rate, travel(r, delta, half) / half);
      double d = 0.0;
      if (!within(r, floor + rate * half, d)) continue;
      if (d < floor) {
        out.clear = false;
        out.parameter = mid;
        out.row = r;
        out.distance = d;
        promote_row(r);
        return out;
      }
      // Certified within reach of mid; what is left on either side goes on.
      const double reach = (d - floor) / rate;
      if (!(reach > 0.0)) {
        out.clear = false;
        out.capped = true;
        ++capped_;
        out.parameter = mid;
        return out;
      }
      if (mid - reach > item.a) stretches_.push_back({r, item.a, mid - reach});
      if (mid + reach < item.b) stretches_.push_back({r, mid + reach, item.b});
    }
    return out;
  }

  // The smallest signed distance over every row at q, and its row (branch and bound: rows are
  // computed in the order of their bounds until the next bound is above the best distance).
  Nearest nearest(const Eigen::VectorXd& q) {
    place(q);
    return nearest_placed();
  }

  // At the placed configuration: the nearest row (branch and bound, the rows in the order of
  // their bounds).
  Nearest nearest_placed() {
    bounds_.clear();
    for (const int r : order_) bounds_.emplace_back(lower_bound(r), r);
    std::sort(bounds_.begin(), bounds_.end());
    Nearest best;
    for (const auto& [bound, r] : bounds_) {
      if (bound >= best.distance) break;
      const double d = exact(r, false);
      if (d < best.distance) best.distance = d, best.row = r;
    }
    return best;
  }

  // At the placed configuration along a path: the nearest row, and the distance of every row
  // nearer than `reach` into `near` (row order); GJK starts from each row's last direction
  // (consecutive points of a path are near each other). Rows whose bounds clear both `reach`
  // and the best distance so far cost no coal query.
  Nearest nearest_along(double reach, std::vector<std::pair<int, double>>& near) {
    Nearest best;
    cheap_.resize(rows_.size());
    auto visit = [&](int r) {
      if (lower_bound(r) >= std::max(reach, best.distance)) return;
      const double d = exact(r, true);
      if (d < best.distance) best.distance = d, best.row = r;
      if (d < reach) near.emplace_back(r, d);
    };
    for (int r = 0; r < static_cast<int>(rows_.size()); ++r) {
      if (unchecked_[static_cast<std::size_t>(r)]) continue;
      cheap_[static_cast<std::size_t>(r)] = cheap_bound(r);
      if (cheap_[static_cast<std::size_t>(r)] < reach) visit(r);
    }
    for (int r = 0; r < static_cast<int>(rows_.size()); ++r) {
      if (unchecked_[static_cast<std::size_t>(r)]) continue;
      const double cheap = cheap_[static_cast<std::size_t>(r)];
      if (cheap >= reach && cheap < best.distance) visit(r);
    }
    return best;
  }

  // Every row's signed distance at q (the reference of the branch and bound).
  void distances(const Eigen::VectorXd& q, double* out) {
    place(q);
    for (int r = 0; r < static_cast<int>(rows_.size()); ++r)
      out[r] = unchecked_[static_cast<std::size_t>(r)] ? unchecked_distance_ : exact(r, false);
  }

  // Bodies at q: joint placements (pinocchio::forwardKinematics on the scene's own data), each
  // body's shape transform, bounding sphere center and box.
  // (Each body's pose is computed when first asked for at this configuration.)
  void place(const Eigen::VectorXd& q) {
    pinocchio::forwardKinematics(model_, data_, q);
    ++place_stamp_;
  }

  // Body b at the placed configuration: its shape transform, bounding sphere and box.
  const BodyPose& pose(int b) const {
    const auto k = static_cast<std::size_t>(b);
    BodyPose& pose = poses_[k];
    if (pose_stamp_[k] == place_stamp_) return pose;
    const SampleBody& body = bodies_[k];
    const pinocchio::SE3& joint = data_.oMi[body.joint];
    const pinocchio::SE3 shape = joint * body.placement;
    pose.tf.setRotation(shape.rotation());
    pose.tf.setTranslation(shape.translation());
    pose.sphere = joint.act(body.sphere_center);
    pose.box.center = shape.act(body.box_center);
    pose.box.rot = shape.rotation();
    pose.box.half = body.box_half;
    pose_stamp_[k] = place_stamp_;
    return pose;
  }

  // The centers of body b's balls at the placed configuration.
  const std::vector<Eigen::Vector3d>& balls(int b) const {
    const auto k = static_cast<std::size_t>(b);
    std::vector<Eigen::Vector3d>& out = poses_[k].balls;
    if (ball_stamp_[k] == place_stamp_) return out;
    const SampleBody& body = bodies_[k];
    const pinocchio::SE3& joint = data_.oMi[body.joint];
    for (std::size_t i = 0; i < body.balls.size(); ++i) out[i] = joint.act(body.balls[i].center);
    ball_stamp_[k] = place_stamp_;
    return out;
  }

 private:
  // The first row (in the check order) within margin + resolution at the placed
  // configuration, moved to the front of the order, and its distance in d; -1 if none.
  int contact(double& d) {
    const double threshold = margin_ + resolution_;
    for (std::size_t k = 0; k < order_.size(); ++k) {
      const int r = order_[k];
      if (!within(r, threshold, d)) continue;
      promote(k);
      return r;
    }
    return -1;
  }

  // Move the row at position k of the check order to the front: a configuration near one in
  // contact is most likely in contact through the same pair.
  void promote(std::size_t k) {
    if (k == 0) return;
    const int r = order_[k];
    std::move_backward(order_.begin(), order_.begin() + static_cast<std::ptrdiff_t>(k),
                       order_.begin() + static_cast<std::ptrdiff_t>(k) + 1);
    order_[0] = r;
  }
  void promote_row(int r) {
    const auto it = std::find(order_.begin(), order_.end(), r);
    if (it != order_.end()) promote(static_cast<std::size_t>(it - order_.begin()));
  }

  // How far any point of body b can move over a span of half-length `half` around the placed
  // configuration, relative to the frame of joint `stop` (its joints below `stop` move, those
  // at and above it do not): from the body's own joint up, E <- E (1 + half |dq_k|) +
  // half |dq_k| R_k for a revolute joint k, R_k the largest distance of the balls that hold
  // the body from k's axis at the placed configuration (a point's distance from the axis changes
  // by at most E over the span, E its motion relative to k's frame), and E <- E + half |dq_k|
  // for a prismatic joint.
  double body_travel(int b, const Eigen::VectorXd& delta, double half,
                     pinocchio::JointIndex stop) const {
    const SampleBody& body = bodies_[static_cast<std::size_t>(b)];
    const std::vector<Eigen::Vector3d>& centers = balls(b);
    double e = 0.0;
    for (const pinocchio::JointIndex j : chains_[static_cast<std::size_t>(b)]) {
      if (j == stop) break;
      const double turn = half * std::abs(delta[velocity_index_[j]]);
      if (turn == 0.0) continue;
      if (prismatic_[j]) {
        e += turn;
        continue;
      }
      const pinocchio::SE3& frame = data_.oMi[j];
      const Eigen::Vector3d axis = frame.rotation() * axis_[j];
      double lever = 0.0;  // the farthest point of the body's balls from the axis
      for (std::size_t k = 0; k < centers.size(); ++k)
        lever = std::max(lever, (centers[k] - frame.translation()).cross(axis).norm() +
                                    body.balls[k].radius);
      e = e * (1.0 + turn) + turn * lever;
    }
    return e;
  }

  // How much row r's distance can change within `half` of the placed configuration along
  // delta: its body's travel (both bodies' travel relative to their common joint for a self
  // pair); a body's travel is kept for the placement and half it was computed for.
  double travel(int r, const Eigen::VectorXd& delta, double half) {
    const SampleRow& row = rows_[static_cast<std::size_t>(r)];
    if (row.kind == RowKind::kSelf) {
      const pinocchio::JointIndex common = common_[static_cast<std::size_t>(r)];
      return body_travel(row.a, delta, half, common) + body_travel(row.b, delta, half, common);
    }
    const auto b = static_cast<std::size_t>(row.a);
    if (travel_stamp_[b] != place_stamp_ || travel_half_[b] != half) {
      travel_[b] = body_travel(row.a, delta, half, 0);
      travel_stamp_[b] = place_stamp_;
      travel_half_[b] = half;
    }
    return travel_[b];
  }

  // Lower bounds on a body's distance from the balls that hold it: to an obstacle, to another
  // body.
  double balls_to_obstacle(int b, const SampleObstacle& o) const {
    const SampleBody& body = bodies_[static_cast<std::size_t>(b)];
    const std::vector<Eigen::Vector3d>& centers = balls(b);
    double bound = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < body.balls.size(); ++k)
      bound = std::min(bound, o.distance(o.inverse.act(centers[k])) - body.balls[k].radius);
    return bound;
  }
  double balls_to_body(int a, int b) const {
    const SampleBody& ba = bodies_[static_cast<std::size_t>(a)];
    const SampleBody& bb = bodies_[static_cast<std::size_t>(b)];
    const std::vector<Eigen::Vector3d>& ca = balls(a);
    const std::vector<Eigen::Vector3d>& cb = balls(b);
    double bound = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < ba.balls.size(); ++i)
      for (std::size_t j = 0; j < bb.balls.size(); ++j)
        bound = std::min(bound, (ca[i] - cb[j]).norm() - ba.balls[i].radius -
                                    bb.balls[j].radius);
    return bound;
  }

  // A lower bound on row r's distance at the placed configuration from the bounding volumes
  // (-inf when they overlap, no bound); enclosure rows are exact.
  double lower_bound(int r) const {
    const SampleRow& row = rows_[static_cast<std::size_t>(r)];
    const BodyPose& pa = pose(row.a);
    const SampleBody& ba = bodies_[static_cast<std::size_t>(row.a)];
    double bound = -std::numeric_limits<double>::infinity();
    if (row.kind == RowKind::kObstacle) {
      const SampleObstacle& o = obstacles_[static_cast<std::size_t>(row.b)];
      bound = std::max({point_box_distance(pa.sphere, o.lo, o.hi) - ba.sphere_radius,
                        balls_to_obstacle(row.a, o), box_gap(pa.box, o.box)});
    } else if (row.kind == RowKind::kSelf) {
      const BodyPose& pb = pose(row.b);
      const SampleBody& bb = bodies_[static_cast<std::size_t>(row.b)];
      bound = std::max({(pa.sphere - pb.sphere).norm() - ba.sphere_radius - bb.sphere_radius,
                        balls_to_body(row.a, row.b), box_gap(pa.box, pb.box)});
    } else {
      return enclosure(r);
    }
    return bound > 0.0 ? bound : -std::numeric_limits<double>::infinity();
  }

  // Whether row r's distance at the placed configuration is at most `threshold`; if so, its
  // distance (coal's, or the enclosure's closed form) in d.
  bool within(int r, double threshold, double& d) {
    const SampleRow& row = rows_[static_cast<std::size_t>(r)];
    if (row.kind == RowKind::kEnclosure) {
      d = enclosure(r);
      return d <= threshold;
    }
    const BodyPose& pa = pose(row.a);
    const SampleBody& ba = bodies_[static_cast<std::size_t>(row.a)];
    const coal::Transform3s* second = nullptr;
    if (row.kind == RowKind::kObstacle) {
      const SampleObstacle& o = obstacles_[static_cast<std::size_t>(row.b)];
      if (point_box_distance(pa.sphere, o.lo, o.hi) - ba.sphere_radius > threshold) return false;
      if (balls_to_obstacle(row.a, o) > threshold) return false;
      if (box_gap(pa.box, o.box) > threshold) return false;
      second = &o.tf;
    } else {
      const BodyPose& pb = pose(row.b);
      const SampleBody& bb = bodies_[static_cast<std::size_t>(row.b)];
      if ((pa.sphere - pb.sphere).norm() - ba.sphere_radius - bb.sphere_radius > threshold)
        return false;
      if (balls_to_body(row.a, row.b) > threshold) return false;
      if (box_gap(pa.box, pb.box) > threshold) return false;
      second = &pb.tf;
    }
    ++narrow_;
    // GJK starts from the row's last separating direction and support vertices: consecutive
    // queries of a row are near each other (a yes/no answer does not depend on the start).
    collision_request_.security_margin = threshold;
    collision_request_.cached_gjk_guess = guess_[static_cast<std::size_t>(r)];
    collision_request_.cached_support_func_guess = hint_[static_cast<std::size_t>(r)];
    collision_result_.clear();
    (*collide_[static_cast<std::size_t>(r)])(pa.tf, *second, collision_request_,
                                             collision_result_);
    guess_[static_cast<std::size_t>(r)] = collision_result_.cached_gjk_guess;
    hint_[static_cast<std::size_t>(r)] = collision_result_.cached_support_func_guess;
    if (!collision_result_.isCollision()) return false;
    d = collision_result_.distance_lower_bound + threshold;
    return true;
  }

  // Row r's signed distance at the placed configuration (coal, from the same initial guess
  // every time, as robots.BodyScene computes it).
  // (warm: GJK starts from the row's last direction instead, within GJK's tolerance of the
  // same distance.)
  double exact(int r, bool warm) {
    const SampleRow& row = rows_[static_cast<std::size_t>(r)];
    if (row.kind == RowKind::kEnclosure) return enclosure(r);
    const BodyPose& pa = pose(row.a);
    const coal::Transform3s& second = row.kind == RowKind::kObstacle
                                          ? obstacles_[static_cast<std::size_t>(row.b)].tf
                                          : pose(row.b).tf;
    ++narrow_;
    const auto k = static_cast<std::size_t>(r);
    distance_request_.cached_gjk_guess = warm ? distance_guess_[k] : coal::Vec3s(1, 0, 0);
    if (warm)
      distance_request_.cached_support_func_guess = distance_hint_[k];
    else
      distance_request_.cached_support_func_guess.setZero();
    distance_result_.clear();
    const double d = (*distance_[k])(pa.tf, second, distance_request_, distance_result_);
    distance_guess_[k] = distance_result_.cached_gjk_guess;
    distance_hint_[k] = distance_result_.cached_support_func_guess;
    return d;
  }

  // The cheapest bound on row r's distance: its bodies' bounding spheres against the
  // obstacle's world AABB or each other (-inf when they overlap); enclosure rows are exact.
  double cheap_bound(int r) const {
    const SampleRow& row = rows_[static_cast<std::size_t>(r)];
    const BodyPose& pa = pose(row.a);
    const SampleBody& ba = bodies_[static_cast<std::size_t>(row.a)];
    if (row.kind == RowKind::kEnclosure) return enclosure(r);
    double bound;
    if (row.kind == RowKind::kObstacle) {
      const SampleObstacle& o = obstacles_[static_cast<std::size_t>(row.b)];
      bound = point_box_distance(pa.sphere, o.lo, o.hi) - ba.sphere_radius;
    } else {
      bound = (pa.sphere - pose(row.b).sphere).norm() - ba.sphere_radius -
              bodies_[static_cast<std::size_t>(row.b)].sphere_radius;
    }
    return bound > 0.0 ? bound : -std::numeric_limits<double>::infinity();
  }

  // The clearance of body a's farthest point from enclosure b: R - max |x - c| - core radius.
  double enclosure(int r) const {
    const SampleRow& row = rows_[static_cast<std::size_t>(r)];
    const SampleBody& body = bodies_[static_cast<std::size_t>(row.a)];
    const pinocchio::SE3& joint = data_.oMi[body.joint];
    const Eigen::Vector3d& c = enclosure_center_[static_cast<std::size_t>(row.b)];
    double far = 0.0;
    for (const Eigen::Vector3d& x : body.core) far = std::max(far, (joint.act(x) - c).norm());
    return enclosure_radius_[static_cast<std::size_t>(row.b)] - far - body.core_radius;
  }

  const SampleModel& model_;
  SampleData data_;
  std::vector<SampleBody> bodies_;
  std::vector<SampleObstacle> obstacles_;
  std::vector<Eigen::Vector3d> enclosure_center_;
  std::vector<double> enclosure_radius_;
  Eigen::MatrixXd weights_;  // (rows, nv)
  double margin_, resolution_;
  long max_evaluations_;
  double probe_step_;  // finest spacing of a motion's probes, in its largest joint change
  double unchecked_distance_;      // what an unchecked row's distance reads [m]
  std::vector<char> unchecked_;    // per row: left out of every check
  std::vector<SampleRow> rows_;
  std::vector<std::unique_ptr<coal::ComputeCollision>> collide_;
  std::vector<std::unique_ptr<coal::ComputeDistance>> distance_;
  coal::CollisionRequest collision_request_;
  coal::CollisionResult collision_result_;
  std::vector<coal::Vec3s> guess_;                  // per row: GJK's last direction
  std::vector<coal::support_func_guess_t> hint_;  // per row: its last support vertices
  coal::DistanceRequest distance_request_;
  coal::DistanceResult distance_result_;
  mutable std::vector<BodyPose> poses_;
  mutable std::vector<long> pose_stamp_, ball_stamp_;  // the placement each pose is of
  long place_stamp_ = 0;
  std::vector<int> order_;  // the checked rows, in the state check's order (last contact first)
  Eigen::VectorXd lower_, upper_;
  Eigen::VectorXd rates_;
  std::vector<Stretch> stretches_;
  std::vector<std::pair<double, int>> bounds_;
  std::vector<double> cheap_;
  std::vector<coal::Vec3s> distance_guess_;                  // per row: GJK's last direction
  std::vector<coal::support_func_guess_t> distance_hint_;  // and its support vertices
  std::vector<Eigen::Vector3d> axis_;  // per joint, in its frame
  std::vector<char> prismatic_;
  std::vector<long> velocity_index_;
  std::vector<std::vector<pinocchio::JointIndex>> chains_;  // per body, its own joint first
  std::vector<pinocchio::JointIndex> common_;               // per row: a self pair's shared joint
  std::vector<long> travel_stamp_;  // per body: the placement its travel is of
  std::vector<double> travel_, travel_half_;
  long states_ = 0, motions_ = 0, evaluations_ = 0, narrow_ = 0, capped_ = 0;
};

}  // namespace armplan_native
