// The compiled whole-body core: the momentum QP (assembly, proxsuite dense solve, fallback) and the
// inverse dynamics of one QP tick. Plain Eigen at this interface, so that the bindings' translation unit
// compiles neither Pinocchio nor proxsuite.
#pragma once

#include "tasks.hpp"

#include <Eigen/Core>

#include <array>
#include <memory>
#include <string>
#include <vector>

namespace atlas_core {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstRowMap = Eigen::Map<const RowMatrix>;
using ConstVecMap = Eigen::Map<const Eigen::VectorXd>;

// The fields of atlas_env.controller.qp.QPSettings (same names, same meaning).
struct QPSettings {
  double vdot_weight = 0.005;
  double rho_weight = 1e-5;
  double rho_rate_weight = 1e-4;
  double rho_min_n = 4.0;
  double rho_max_n = 3000.0;
  double max_joint_acceleration = 200.0;
  double joint_limit_horizon_s = 0.08;
  double eps_abs = 1e-6;
  int max_iter = 200;
};

constexpr int kSides = 2;
constexpr int kPointsPerFoot = 4;
constexpr int kPoints = kSides * kPointsPerFoot;
constexpr int kBasisPerPoint = 4;
constexpr int kRho = kPoints * kBasisPerPoint;

// One tick's inputs, already checked for shape and finiteness by the bindings (row-major views).
struct SolveInput {
  ConstVecMap q, v;
  ConstRowMap task_jacobian;  // (k, nv)
  ConstVecMap task_target, task_weight;  // (k,)
  ConstRowMap centroidal_map;  // (6, nv)
  ConstVecMap centroidal_drift;  // (6,)
  ConstRowMap contact_points;  // (8, 3): the left foot's 4 sole corners, then the right's
  ConstVecMap com;  // (3,)
  bool in_contact[kSides];
  ConstRowMap foot_jacobians;  // (2 * 6, nv): the left foot's (6, nv) world-aligned Jacobian, then the right's
  ConstRowMap foot_positions;  // (2, 3)
};

struct SolveResult {
  Eigen::VectorXd vdot;  // (nv,)
  Eigen::VectorXd rho;  // (32,)
  RowMatrix contact_forces;  // (8, 3)
  Eigen::VectorXd joint_torque;  // (nv - 6,)
  Eigen::VectorXd base_residual;  // (6,) floating-base rows of the inverse dynamics
  bool solved = false;  // false: the previous solution was reused (the fallback)
  std::string status;
  int iterations = 0;
  double newton_euler_residual = 0.0;
  double assembly_s = 0.0, solve_s = 0.0, inverse_dynamics_s = 0.0;
};

// dynamics.compute_terms without the contact points: kinematics, Jacobians and centroidal terms at (q, v),
// world-aligned and [linear; angular]. Frame arrays are stacked in the order asked for (F frames).
struct TermsResult {
  Eigen::Vector3d com, com_velocity;
  Eigen::Matrix<double, 6, 1> momentum;  // h = A v about the CoM
  RowMatrix centroidal_map;  // (6, nv)
  Eigen::Matrix<double, 6, 1> centroidal_drift;  // Adot v
  RowMatrix frame_positions;  // (F, 3)
  RowMatrix frame_rotations;  // (3 F, 3): frame f's world-from-frame rotation in rows 3 f .. 3 f + 2
  RowMatrix frame_velocities;  // (F, 6)
  RowMatrix frame_jacobians;  // (6 F, nv)
  RowMatrix frame_drifts;  // (F, 6): classical accelerations at vdot = 0
};

// What the tasks of one QP tick are made of, set once: balance.BalanceConfig's gains, weights and margin,
// walking.WalkingConfig's swing-foot gains and weights, and the robot's posture joints and sole corners.
struct TaskConfig {
  PDGains pelvis_height, pelvis_orientation, chest_orientation, posture, swing_foot;
  double foot_hold_kd = 0.0, angular_momentum_kd = 0.0, support_margin_m = 0.0;
  Vec6 pelvis_weight = Vec6::Zero(), chest_weight = Vec6::Zero(), foot_weight = Vec6::Zero();
  Vec6 momentum_weight = Vec6::Zero(), swing_weight = Vec6::Zero();
  std::vector<int> posture_v_indices;  // the posture joints' indices in v
  Eigen::Matrix<double, kPoints, 3, Eigen::RowMajor> sole_corners_in_foot;  // l's four, then r's, foot frame
  int balance_frames[4] = {-1, -1, -1, -1};  // pelvis, chest, left foot, right foot: the first frames of terms()
};

// One QP tick's references from Python's behaviours (balance.StandingBalance.core_request), checked by the
// bindings. The kinematics are those of the core's last terms() call (its first four frames: pelvis, chest,
// left foot, right foot).
struct TickInput {
  double time_s = 0.0, dt_s = 0.0, omega0 = 1.0;
  bool in_contact[kSides] = {true, true};
  Vec2 icp_des = Vec2::Zero(), icp_rate_des = Vec2::Zero();
  IcpGains icp_gains;
  Mat3 pelvis_rotation_ref = Mat3::Identity(), chest_rotation_ref = Mat3::Identity();
  bool chest_orientation_task = true;  // false: a chest goal's joint task (among the extra rows) holds the back
  Vec3 pelvis_height_ref = Vec3::Zero();  // z, zdot, zddot
  Eigen::VectorXd posture_ref, posture_weight;  // (posture_size,)
  RowMatrix extra_jacobian;  // (k, nv) rows of the goals' tasks, evaluated in Python (k may be 0)
  Eigen::VectorXd extra_target, extra_weight;
};

struct TickResult {
  SolveResult solution;
  Vec2 icp = Vec2::Zero(), icp_des = Vec2::Zero(), cmp_des = Vec2::Zero();
  bool cmp_projected = false;
  RowMatrix support_hull;  // (N, 2) CCW
  double tasks_s = 0.0;
};

class WholeBodyCore {
 public:
  WholeBodyCore(const std::string& mjcf_path, const QPSettings& settings, double friction_coefficient);
  ~WholeBodyCore();
  WholeBodyCore(const WholeBodyCore&) = delete;
  WholeBodyCore& operator=(const WholeBodyCore&) = delete;

  void reset();
  SolveResult solve(const SolveInput& in);
  // q (nq,), v (nv,) checked by the caller; frame_ids from frame_id().
  TermsResult terms(const ConstVecMap& q, const ConstVecMap& v, const std::vector<int>& frame_ids);
  int frame_id(const std::string& name) const;  // -1: no such frame

  // The per-tick task evaluation: configure once, then one tick() per QP tick after terms().
  void configure_tasks(const TaskConfig& config);
  bool tasks_configured() const;
  const TaskConfig& task_config() const;
  int posture_size() const;
  // The swing foot's trajectory (planned in Python), from start_time_s; reset_limiter for a new swing (a
  // replanned swing keeps its acceleration limiter's state).
  void set_swing(int side, const SwingTrajectory& trajectory, double start_time_s, bool reset_limiter);
  void clear_swing();
  TickResult tick(const TickInput& in);
  // The stacked task rows of the last tick (for the stage-by-stage equivalence tests).
  const RowMatrix& last_task_jacobian() const;
  const Eigen::VectorXd& last_task_target() const;
  const Eigen::VectorXd& last_task_weight() const;

  int nq() const;
  int nv() const;
  double total_mass() const;
  const std::vector<std::string>& joint_names() const;
  Eigen::VectorXd position_lower() const;  // (nv - 6,)
  Eigen::VectorXd position_upper() const;
  RowMatrix friction_basis() const;  // (4, 3)
  const QPSettings& settings() const;
  double friction_coefficient() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace atlas_core
