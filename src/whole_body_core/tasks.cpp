// The behaviours' per-tick arithmetic (tasks.hpp), in the order of operations of the Python reference.
#include "tasks.hpp"

#include <pinocchio/spatial.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace atlas_core {

namespace {

constexpr double kGeomTolM = 1e-12;  // support_polygon._GEOM_TOL_M
constexpr double kSmallAngleRad = 0.1;  // trajectories._SMALL_ANGLE_RAD

double cross2(const Vec2& o, const Vec2& a, const Vec2& p) {
  return (a.x() - o.x()) * (p.y() - o.y()) - (a.y() - o.y()) * (p.x() - o.x());
}

// tasks._clip_norm
void clip_norm(Eigen::Ref<Eigen::VectorXd> x, double limit) {
  if (limit == INFINITY) return;
  const double n = std::sqrt(x.dot(x));
  if (n > limit) x *= limit / n;
}

// support_polygon.convex_hull: Andrew's monotone chain with a scale-aware collinearity tolerance.
std::vector<Vec2> convex_hull(std::vector<Vec2> points) {
  std::sort(points.begin(), points.end(),
            [](const Vec2& a, const Vec2& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  points.erase(std::unique(points.begin(), points.end()), points.end());
  if (points.size() <= 2) return points;
  double scale = 1.0;
  for (const Vec2& p : points) scale = std::max(scale, std::max(std::abs(p.x()), std::abs(p.y())));
  const double tol = 1e-12 * std::pow(scale, 2.0);
  auto half = [tol](const std::vector<Vec2>& seq) {
    std::vector<Vec2> chain;
    for (const Vec2& p : seq) {
      while (chain.size() >= 2 && !(cross2(chain[chain.size() - 2], chain.back(), p) > tol)) chain.pop_back();
      chain.push_back(p);
    }
    return chain;
  };
  std::vector<Vec2> lower = half(points);
  std::vector<Vec2> reversed(points.rbegin(), points.rend());
  std::vector<Vec2> upper = half(reversed);
  std::vector<Vec2> hull(lower.begin(), lower.end() - 1);
  hull.insert(hull.end(), upper.begin(), upper.end() - 1);
  return hull;
}

// support_polygon._half_planes
SupportPolygon half_planes(std::vector<Vec2> hull) {
  SupportPolygon out;
  const std::size_t n = hull.size();
  out.hull = std::move(hull);
  if (n < 2) return out;
  std::vector<Vec2> edges(n);
  std::vector<double> lengths(n);
  double min_length = INFINITY, max_length = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    edges[i] = out.hull[(i + 1) % n] - out.hull[i];
    lengths[i] = std::sqrt(edges[i].x() * edges[i].x() + edges[i].y() * edges[i].y());
    min_length = std::min(min_length, lengths[i]);
    max_length = std::max(max_length, lengths[i]);
  }
  if (min_length <= kGeomTolM) throw std::invalid_argument("hull_ccw has repeated consecutive vertices");
  if (n < 3) return out;
  double min_turn = INFINITY, turn_sum = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2& e = edges[i];
    const Vec2& f = edges[(i + 1) % n];
    const double turn = e.x() * f.y() - e.y() * f.x();
    min_turn = std::min(min_turn, turn);
    turn_sum += turn;
  }
  if (min_turn < -1e-9 * std::pow(max_length, 2.0)) throw std::invalid_argument("hull_ccw must be convex and CCW");
  if (turn_sum <= 0.0) throw std::invalid_argument("hull_ccw has no area or is clockwise");
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2 normal(-edges[i].y() / lengths[i], edges[i].x() / lengths[i]);
    out.normals.push_back(normal);
    out.offsets.push_back(normal.x() * out.hull[i].x() + normal.y() * out.hull[i].y());
  }
  return out;
}

double min_slack(const SupportPolygon& p, const Vec2& point) {
  double slack = INFINITY;
  for (std::size_t i = 0; i < p.normals.size(); ++i) {
    slack = std::min(slack, (p.normals[i].x() * point.x() + p.normals[i].y() * point.y()) - p.offsets[i]);
  }
  return slack;
}

// support_polygon._closest_on_boundary
Vec2 closest_on_boundary(const Vec2& point, const std::vector<Vec2>& poly) {
  if (poly.size() == 1) return poly[0];
  const std::size_t edges = poly.size() > 2 ? poly.size() : 1;
  Vec2 best = poly[0];
  double best_gap = INFINITY;
  for (std::size_t i = 0; i < edges; ++i) {
    const Vec2& start = poly[i];
    const Vec2 edge = poly[(i + 1) % poly.size()] - start;
    const double length2 = std::pow(edge.x(), 2.0) + std::pow(edge.y(), 2.0);
    const Vec2 rel = point - start;
    const double along = std::min(std::max((rel.x() * edge.x() + rel.y() * edge.y()) / length2, 0.0), 1.0);
    const Vec2 candidate = start + along * edge;
    const Vec2 gap = candidate - point;
    const double gap2 = std::pow(gap.x(), 2.0) + std::pow(gap.y(), 2.0);
    if (gap2 < best_gap) {  // the first of equal minima, as argmin
      best_gap = gap2;
      best = candidate;
    }
  }
  return best;
}

// support_polygon._shrink_by_offsetting: false when an edge collapses.
bool shrink_by_offsetting(const SupportPolygon& p, double margin, std::vector<Vec2>& shrunk) {
  const std::size_t n = p.hull.size();
  shrunk.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2& previous = p.normals[(i + n - 1) % n];
    const Vec2& normal = p.normals[i];
    const double denom = 1.0 + (previous.x() * normal.x() + previous.y() * normal.y());
    if (denom <= 1e-9) return false;
    shrunk[i] = p.hull[i] + margin * (previous + normal) / denom;
  }
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2 old_edge = p.hull[(i + 1) % n] - p.hull[i];
    const Vec2 new_edge = shrunk[(i + 1) % n] - shrunk[i];
    if (old_edge.x() * new_edge.x() + old_edge.y() * new_edge.y() <= 1e-14) return false;
  }
  return true;
}

// support_polygon.polygon_inradius: the Chebyshev centre by enumerating triples of active edges.
std::pair<double, Vec2> polygon_inradius(const SupportPolygon& p) {
  const std::size_t n = p.hull.size();
  double best_r = -INFINITY;
  Vec2 best_c = Vec2::Zero();
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 1; j < n; ++j)
      for (std::size_t k = j + 1; k < n; ++k) {
        Eigen::Matrix3d lhs;
        Eigen::Vector3d rhs;
        const std::size_t idx[3] = {i, j, k};
        for (int r = 0; r < 3; ++r) {
          lhs.row(r) << p.normals[idx[r]].x(), p.normals[idx[r]].y(), -1.0;
          rhs(r) = p.offsets[idx[r]];
        }
        if (!(std::abs(lhs.determinant()) > 1e-12)) continue;
        const Eigen::Vector3d sol = lhs.partialPivLu().solve(rhs);
        bool feasible = true;
        for (std::size_t e = 0; e < n && feasible; ++e) {
          const double slack = (sol(0) * p.normals[e].x() + sol(1) * p.normals[e].y()) - sol(2) - p.offsets[e];
          feasible = slack >= -1e-9;
        }
        if (feasible && sol(2) > best_r) {
          best_r = sol(2);
          best_c = sol.head<2>();
        }
      }
  return {best_r, best_c};
}

// support_polygon._clip_half_plane (Sutherland-Hodgman)
std::vector<Vec2> clip_half_plane(const std::vector<Vec2>& poly, const Vec2& normal, double offset) {
  std::vector<double> dist(poly.size());
  bool all_inside = true, any_inside = false;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    dist[i] = (poly[i].x() * normal.x() + poly[i].y() * normal.y()) - offset;
    const bool inside = dist[i] >= -kGeomTolM;
    all_inside = all_inside && inside;
    any_inside = any_inside || inside;
  }
  if (all_inside) return poly;
  if (!any_inside) return {};
  std::vector<Vec2> out;
  for (std::size_t k = 0; k < poly.size(); ++k) {
    const std::size_t j = (k + 1) % poly.size();
    const bool in_k = dist[k] >= -kGeomTolM, in_j = dist[j] >= -kGeomTolM;
    if (in_k) out.push_back(poly[k]);
    if (in_k != in_j) out.push_back(poly[k] + (poly[j] - poly[k]) * dist[k] / (dist[k] - dist[j]));
  }
  return out;
}

// support_polygon._shrink_by_clipping
std::vector<Vec2> shrink_by_clipping(const SupportPolygon& p, double margin) {
  const auto [radius, centre] = polygon_inradius(p);
  margin = std::min(margin, radius * (1.0 - 1e-9));
  std::vector<Vec2> poly = p.hull;
  for (std::size_t i = 0; i < p.normals.size(); ++i) {
    poly = clip_half_plane(poly, p.normals[i], p.offsets[i] + margin);
    if (poly.empty()) return {centre};
  }
  std::vector<Vec2> kept;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    if ((poly[i] - poly[(i + poly.size() - 1) % poly.size()]).norm() > 1e-7) kept.push_back(poly[i]);
  }
  return kept.empty() ? std::vector<Vec2>{poly[0]} : kept;
}

// trajectories._sinc_terms: sin(a)/a, (1-cos a)/a^2, (a-sin a)/a^3, with series for small a.
Vec3 sinc_terms(double angle) {
  if (angle < kSmallAngleRad) {
    const double a2 = angle * angle;
    return {1.0 - a2 / 6.0 + a2 * a2 / 120.0 - std::pow(a2, 3.0) / 5040.0,
            0.5 - a2 / 24.0 + a2 * a2 / 720.0 - std::pow(a2, 3.0) / 40320.0,
            1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0 - std::pow(a2, 3.0) / 362880.0};
  }
  const double s = std::sin(angle), c = std::cos(angle);
  return {s / angle, (1.0 - c) / std::pow(angle, 2.0), (angle - s) / std::pow(angle, 3.0)};
}

Mat3 hat(const Vec3& w) {
  Mat3 m;
  m << 0.0, -w(2), w(1), w(2), 0.0, -w(0), -w(1), w(0), 0.0;
  return m;
}

Mat3 matmul3(const Mat3& a, const Mat3& b) {
  Mat3 out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = a(i, 0) * b(0, j) + a(i, 1) * b(1, j) + a(i, 2) * b(2, j);
  return out;
}

Vec3 matvec3(const Mat3& a, const Vec3& x) {
  Vec3 out;
  for (int i = 0; i < 3; ++i) out(i) = a(i, 0) * x(0) + a(i, 1) * x(1) + a(i, 2) * x(2);
  return out;
}

// trajectories.so3_exp
Mat3 so3_exp(const Vec3& w) {
  const Vec3 terms = sinc_terms(std::sqrt(w.dot(w)));
  const Mat3 wx = hat(w);
  return Mat3::Identity() + terms(0) * wx + terms(1) * matmul3(wx, wx);
}

Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a(1) * b(2) - a(2) * b(1), a(2) * b(0) - a(0) * b(2), a(0) * b(1) - a(1) * b(0)};
}

// trajectories._right_jacobian_terms: body angular velocity and acceleration of exp([theta(t)]).
std::pair<Vec3, Vec3> right_jacobian_terms(const Vec3& t, const Vec3& td, const Vec3& tdd) {
  const double a = std::sqrt(t.dot(t));
  const Vec3 terms = sinc_terms(a);
  const double coef_a = terms(1), coef_b = terms(2);
  double da_over_a, db_over_a;
  if (a < kSmallAngleRad) {
    const double a2 = a * a;
    da_over_a = -1.0 / 12.0 + a2 / 180.0 - a2 * a2 / 6720.0;
    db_over_a = -1.0 / 60.0 + a2 / 1260.0 - a2 * a2 / 60480.0;
  } else {
    const double s = std::sin(a), c = std::cos(a);
    da_over_a = (a * s - 2.0 * (1.0 - c)) / std::pow(a, 4.0);
    db_over_a = (a * (1.0 - c) - 3.0 * (a - s)) / std::pow(a, 5.0);
  }
  const Vec3 cross_t_td = cross(t, td), t_x_cross = cross(t, cross_t_td), t_x_tdd = cross(t, tdd);
  const Vec3 t_x_t_x_tdd = cross(t, t_x_tdd), td_x_cross = cross(td, cross_t_td);
  const double radial_rate = t(0) * td(0) + t(1) * td(1) + t(2) * td(2);
  const double coef_a_dot = da_over_a * radial_rate, coef_b_dot = db_over_a * radial_rate;
  Vec3 omega_body, omegadot_body;
  for (int i = 0; i < 3; ++i) {
    omega_body(i) = td(i) - coef_a * cross_t_td(i) + coef_b * t_x_cross(i);
    const double jr_theta_ddot = tdd(i) - coef_a * t_x_tdd(i) + coef_b * t_x_t_x_tdd(i);
    const double jr_dot_theta_dot = -coef_a_dot * cross_t_td(i) + coef_b_dot * t_x_cross(i) + coef_b * td_x_cross(i);
    omegadot_body(i) = jr_theta_ddot + jr_dot_theta_dot;
  }
  return {omega_body, omegadot_body};
}

// trajectories.evaluate_quintic of C columns: rows position, velocity, acceleration.
template <int C>
Eigen::Matrix<double, 3, C> evaluate_quintic(const Eigen::Matrix<double, 6, C, (C == 1 ? 0 : Eigen::RowMajor)>& coeffs,
                                             double duration_s, double t) {
  const double x = std::min(std::max(t / duration_s, 0.0), 1.0);
  const double x2 = x * x, x3 = x * x * x;
  const double inv_t = 1.0 / duration_s, inv_t2 = std::pow(inv_t, 2.0);
  const double basis[3][6] = {
      {1.0, x, x2, x3, x3 * x, x3 * x2},
      {0.0, inv_t, 2.0 * x * inv_t, 3.0 * x2 * inv_t, 4.0 * x3 * inv_t, 5.0 * x3 * x * inv_t},
      {0.0, 0.0, 2.0 * inv_t2, 6.0 * x * inv_t2, 12.0 * x2 * inv_t2, 20.0 * x3 * inv_t2}};
  Eigen::Matrix<double, 3, C> out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < C; ++c) {
      double sum = 0.0;
      for (int k = 0; k < 6; ++k) sum += basis[r][k] * coeffs(k, c);
      out(r, c) = sum;
    }
  return out;
}

}  // namespace

AccelerationLimiter::AccelerationLimiter(int size, double max_acceleration, double max_jerk)
    : max_acceleration_(max_acceleration), max_jerk_(max_jerk), previous_(Eigen::VectorXd::Zero(size)) {}

void AccelerationLimiter::reset() {
  started_ = false;
  previous_.setZero();
}

void AccelerationLimiter::apply(Eigen::Ref<Eigen::VectorXd> acc, double dt_s) {
  clip_norm(acc, max_acceleration_);
  if (started_ && std::isfinite(max_jerk_)) {
    Eigen::VectorXd change = acc - previous_;
    clip_norm(change, max_jerk_ * dt_s);
    acc = previous_ + change;
  }
  previous_ = acc;
  started_ = true;
}

Eigen::Matrix2d icp_gain_matrix(const IcpGains& g, double rx, double ry) {
  const double speed = std::hypot(rx, ry);
  const double mean = 0.5 * (g.kp_parallel + g.kp_perpendicular);
  Eigen::Matrix2d k;
  if (speed == 0.0) {
    k << mean, 0.0, 0.0, mean;
    return k;
  }
  const double dx = rx / speed, dy = ry / speed;
  const double weight = std::min(speed / g.direction_rate_threshold_mps, 1.0);
  const double spread = weight * (g.kp_parallel - g.kp_perpendicular);
  const double diag = (1.0 - weight) * mean + weight * g.kp_perpendicular;
  k << diag + spread * dx * dx, spread * dx * dy, spread * dx * dy, diag + spread * dy * dy;
  return k;
}

SupportPolygon support_polygon(const std::vector<Vec2>& points) { return half_planes(convex_hull(points)); }

std::pair<Vec2, bool> project(const SupportPolygon& p, const Vec2& point, double margin) {
  if (p.normals.empty()) {
    const Vec2 closest = closest_on_boundary(point, p.hull);
    if ((closest - point).norm() <= kGeomTolM) return {point, false};
    return {closest, true};
  }
  if (min_slack(p, point) >= margin - kGeomTolM) return {point, false};  // inside: the usual case
  if (margin == 0.0) return {closest_on_boundary(point, p.hull), true};
  std::vector<Vec2> shrunk;
  if (!shrink_by_offsetting(p, margin, shrunk)) {
    shrunk = shrink_by_clipping(p, margin);
    if (shrunk.size() >= 3 && min_slack(half_planes(shrunk), point) >= -kGeomTolM) {
      return {point, false};  // only when the margin was clipped to the inradius
    }
  }
  return {closest_on_boundary(point, shrunk), true};
}

IcpFeedbackResult IcpFeedback::compute(const SupportPolygon& polygon, const Vec2& icp, const Vec2& icp_des,
                                       const Vec2& icp_rate_des, double omega0, double dt_s, const IcpGains& gains,
                                       double support_margin_m) {
  const Vec2 error = icp - icp_des;
  const Eigen::Matrix2d k = icp_gain_matrix(gains, icp_rate_des.x(), icp_rate_des.y());
  const Vec2 feedback(k(0, 0) * error.x() + k(0, 1) * error.y(), k(1, 0) * error.x() + k(1, 1) * error.y());
  const Vec2 cmp_raw = icp - icp_rate_des / omega0 + feedback / omega0 + integral_;
  IcpFeedbackResult out;
  std::tie(out.cmp_des, out.projected) = project(polygon, cmp_raw, support_margin_m);
  if (out.projected) {
    integral_ = integral_ * std::exp(-gains.integral_leak_rate_per_s * dt_s);
  } else {
    Vec2 updated = integral_ + gains.ki / omega0 * error * dt_s;
    const double norm = std::hypot(updated.x(), updated.y());
    if (norm > gains.integral_cap_m) updated *= gains.integral_cap_m / norm;
    integral_ = updated;
  }
  return out;
}

Vec3 rotation_error(const Mat3& rot_ref, const Mat3& rot) {
  const Mat3 delta = matmul3(rot_ref, rot.transpose());
  return pinocchio::log3(delta);
}

SwingReference SwingTrajectory::evaluate(double t) const {
  const double tc = std::min(std::max(t, 0.0), duration_s);
  const Eigen::Matrix<double, 3, 5> p = evaluate_quintic<5>(xy_rot_coeffs, duration_s, tc);
  double z, vz, az;
  if (t > duration_s) {
    z = goal_z + touchdown_velocity_mps * (t - duration_s);
    vz = touchdown_velocity_mps;
    az = 0.0;
  } else {
    const long pieces = static_cast<long>(z_coeffs.size());
    long piece = static_cast<long>(std::upper_bound(z_knots_s.begin(), z_knots_s.end(), tc) - z_knots_s.begin()) - 1;
    piece = std::min(std::max(piece, 0L), pieces - 1);
    const double t0 = z_knots_s[piece];
    const Eigen::Matrix<double, 3, 1> zp = evaluate_quintic<1>(z_coeffs[piece], z_knots_s[piece + 1] - t0, tc - t0);
    z = zp(0);
    vz = zp(1);
    az = zp(2);
  }
  const Vec3 theta = p.block<1, 3>(0, 2).transpose(), theta_dot = p.block<1, 3>(1, 2).transpose();
  const Vec3 theta_ddot = p.block<1, 3>(2, 2).transpose();
  SwingReference out;
  out.pos << p(0, 0), p(0, 1), z;
  out.vel << p(1, 0), p(1, 1), vz;
  out.acc << p(2, 0), p(2, 1), az;
  out.rot = matmul3(rot_base, so3_exp(theta));
  const auto [omega_body, omegadot_body] = right_jacobian_terms(theta, theta_dot, theta_ddot);
  out.omega = matvec3(out.rot, omega_body);
  out.omegadot = matvec3(out.rot, omegadot_body);
  return out;
}

}  // namespace atlas_core
