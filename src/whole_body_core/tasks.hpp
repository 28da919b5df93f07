// The behaviours' per-tick arithmetic of atlas_env.controller (balance.py, icp.py, support_polygon.py,
// tasks.py, trajectories.py, walking.swing_task), operation for operation: the Python code stays the
// readable reference these functions are tested against. Plain Eigen, no Pinocchio algorithms.
#pragma once

#include <Eigen/Core>

#include <utility>
#include <vector>

namespace atlas_core {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat3 = Eigen::Matrix3d;

// tasks.PDGains.
struct PDGains {
  double kp = 0.0, kd = 0.0;
  double max_acceleration = INFINITY, max_jerk = INFINITY;
};

// tasks.AccelerationLimiter (and ScalarAccelerationLimiter for size 1: the norm of a 1-vector is |x|).
class AccelerationLimiter {
 public:
  AccelerationLimiter() = default;
  AccelerationLimiter(int size, double max_acceleration, double max_jerk);
  void reset();
  // Limits ``acc`` in place (norm, then its change since the last call by max_jerk * dt_s).
  void apply(Eigen::Ref<Eigen::VectorXd> acc, double dt_s);

 private:
  double max_acceleration_ = INFINITY, max_jerk_ = INFINITY;
  bool started_ = false;
  Eigen::VectorXd previous_;
};

// icp.IcpFeedbackGains.
struct IcpGains {
  double kp_parallel = 7.5, kp_perpendicular = 5.0, ki = 2.0, integral_cap_m = 0.05;
  double integral_leak_rate_per_s = 2.0, direction_rate_threshold_mps = 0.05;
};

Eigen::Matrix2d icp_gain_matrix(const IcpGains& gains, double rx, double ry);

// support_polygon.SupportPolygon: the convex hull (CCW) of ground points and, for 3 or more vertices, its
// inward unit normals and offsets (inside iff n . p >= b for every edge).
struct SupportPolygon {
  std::vector<Vec2> hull;
  std::vector<Vec2> normals;  // empty for fewer than 3 vertices
  std::vector<double> offsets;
};

SupportPolygon support_polygon(const std::vector<Vec2>& points);
// SupportPolygon.project: (the point, false) inside the polygon shrunk by margin_m, else (the closest point of
// the shrunk polygon's boundary, true).
std::pair<Vec2, bool> project(const SupportPolygon& polygon, const Vec2& point, double margin_m);

// icp.IcpFeedback: the stable ICP law with CMP projection and the integral's anti-windup.
struct IcpFeedbackResult {
  Vec2 cmp_des;
  bool projected = false;
};

class IcpFeedback {
 public:
  void reset() { integral_.setZero(); }
  IcpFeedbackResult compute(const SupportPolygon& polygon, const Vec2& icp, const Vec2& icp_des, const Vec2& icp_rate_des,
                            double omega0, double dt_s, const IcpGains& gains, double support_margin_m);

 private:
  Vec2 integral_ = Vec2::Zero();
};

// trajectories.rotation_error: the world rotation vector log(R_ref R^T).
Vec3 rotation_error(const Mat3& rot_ref, const Mat3& rot);

// trajectories.SwingTrajectory (its evaluate), from the arrays Python planned.
struct SwingReference {
  Vec3 pos, vel, acc;
  Mat3 rot;
  Vec3 omega, omegadot;
};

struct SwingTrajectory {
  double duration_s = 0.0;
  double goal_z = 0.0;
  double touchdown_velocity_mps = 0.0;
  Eigen::Matrix<double, 6, 5, Eigen::RowMajor> xy_rot_coeffs;  // columns x, y, theta (3)
  std::vector<double> z_knots_s;  // pieces + 1
  std::vector<Eigen::Matrix<double, 6, 1>> z_coeffs;  // one quintic per piece
  Mat3 rot_base;

  SwingReference evaluate(double t) const;
};

}  // namespace atlas_core
