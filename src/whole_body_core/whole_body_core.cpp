// The momentum QP and the inverse dynamics of atlas_env.controller (qp.py, contacts.py, dynamics.py),
// operation for operation, so that the Python code stays the reference it is tested against.
#include "whole_body_core.hpp"

#include "model_loader.hpp"

#include <pinocchio/algorithm/centroidal.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/data.hpp>
#include <proxsuite/proxqp/dense/dense.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <unordered_map>
#include <utility>

namespace atlas_core {

// The behaviours' state between QP ticks (balance.StandingBalance's limiters and ICP feedback, walking's
// swing-foot limiter and trajectory) and the stacked rows of the last tick.
struct TaskState {
  bool configured = false;
  TaskConfig config;
  AccelerationLimiter pelvis_orientation, pelvis_height, chest, swing_limiter;
  IcpFeedback icp_feedback;
  double last_pelvis_z_acc = 0.0;
  bool swing_active = false;
  int swing_side = 0;
  double swing_start_time_s = 0.0;
  SwingTrajectory swing;
  RowMatrix jacobian;
  Eigen::VectorXd target, weight;
  int rows = 0;
};

namespace {

namespace dense = proxsuite::proxqp::dense;
using Solver = dense::QP<double>;
using Clock = std::chrono::steady_clock;

constexpr double kFreeBound = 1e8;  // the floating base's accelerations: unbounded in practice

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string status_name(proxsuite::proxqp::QPSolverOutput status) {
  using S = proxsuite::proxqp::QPSolverOutput;
  switch (status) {
    case S::PROXQP_SOLVED: return "PROXQP_SOLVED";
    case S::PROXQP_MAX_ITER_REACHED: return "PROXQP_MAX_ITER_REACHED";
    case S::PROXQP_PRIMAL_INFEASIBLE: return "PROXQP_PRIMAL_INFEASIBLE";
    case S::PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: return "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE";
    case S::PROXQP_DUAL_INFEASIBLE: return "PROXQP_DUAL_INFEASIBLE";
    case S::PROXQP_NOT_RUN: return "PROXQP_NOT_RUN";
  }
  return "UNKNOWN";
}

// contacts.friction_pyramid_basis for the normal z (flat ground): rows normalize(mu cos t, mu sin t, 1).
RowMatrix pyramid_basis(double mu) {
  if (!std::isfinite(mu) || mu <= 0.0) {
    throw std::invalid_argument("friction coefficient must be positive, got " + std::to_string(mu));
  }
  RowMatrix basis(kBasisPerPoint, 3);
  for (int j = 0; j < kBasisPerPoint; ++j) {
    const double theta = 2.0 * M_PI * j / kBasisPerPoint;
    const double x = mu * std::cos(theta), y = mu * std::sin(theta), z = 1.0;
    const double norm = std::sqrt(x * x + y * y + z * z);
    basis(j, 0) = x / norm;
    basis(j, 1) = y / norm;
    basis(j, 2) = z / norm;
  }
  return basis;
}

}  // namespace

struct WholeBodyCore::Impl {
  pinocchio::Model model;
  pinocchio::Data data;
  QPSettings settings;
  double mu;
  RowMatrix basis;  // (4, 3)
  std::vector<std::string> joint_names;
  std::unordered_map<std::string, int> frame_ids;
  double mass = 0.0;
  Eigen::Matrix<double, 6, 1> gravity_wrench;
  int nv;
  // The QP of the feet in contact: x = [vdot; the rho of those feet], n = nv + 16 per foot in contact.
  int contact_set = -1;  // bit s: side s in contact; -1: none chosen yet (the next solve starts cold)
  int n = 0;

  std::unique_ptr<Solver> qp;
  bool initialized = false;
  Eigen::MatrixXd h, a_eq;
  Eigen::VectorXd g, b_eq, lower, upper;
  Eigen::VectorXd prev_vdot, prev_rho;
  bool prev_solved = false;
  double prev_residual = 0.0;

  // Owned copies of the inputs: every computation reads buffers of the same alignment in every call
  // and process (a NumPy view may start anywhere), which keeps Eigen's summation order fixed.
  Eigen::VectorXd q, v, target, weight, drift, vdot_scratch;
  RowMatrix jac, weighted, ag, wrench_matrix, foot_jac, points, foot_positions;
  Eigen::Vector3d com;

  // The last terms() (the kinematics tick() evaluates the tasks on) and the tasks' state between ticks.
  TermsResult terms;
  std::vector<int> terms_frame_ids;
  TaskState tasks;

  Impl(const std::string& path, const QPSettings& s, double friction)
      : model(load_mjcf_model(path)), data(model), settings(s), mu(friction), basis(pyramid_basis(friction)) {
    if (s.max_iter < 1) throw std::invalid_argument("max_iter must be at least 1");
    if (!(s.joint_limit_horizon_s > 0.0)) throw std::invalid_argument("joint_limit_horizon_s must be positive");
    for (std::size_t i = 2; i < model.names.size(); ++i) joint_names.push_back(model.names[i]);
    for (const auto& inertia : model.inertias) mass += inertia.mass();
    for (std::size_t i = 0; i < model.frames.size(); ++i) frame_ids.emplace(model.frames[i].name, static_cast<int>(i));
    // [linear; angular] wrench of gravity about the CoM, from the model's own gravity
    gravity_wrench.setZero();
    gravity_wrench.head<3>() = mass * model.gravity.linear();
    nv = model.nv;
    b_eq.setZero(6);
    wrench_matrix.resize(6, kRho);
    reset();
  }

  static constexpr int kRhoPerFoot = kPointsPerFoot * kBasisPerPoint;

  // qp.MomentumQP._select: the problem of the feet in contact. A new set (a touchdown or a lift-off) gets
  // arrays of its size and a solver that starts cold.
  void select_contact_set(const bool in_contact[kSides]) {
    const int key = (in_contact[0] ? 1 : 0) | (in_contact[1] ? 2 : 0);
    if (key == contact_set) return;
    contact_set = key;
    const int m = kRhoPerFoot * ((in_contact[0] ? 1 : 0) + (in_contact[1] ? 1 : 0));
    n = nv + m;
    h.setZero(n, n);
    g.setZero(n);
    a_eq.setZero(6, n);
    lower.resize(n);
    upper.resize(n);
    lower.head(6).setConstant(-kFreeBound);  // the joints' bounds: each solve's joint_limit_bounds()
    upper.head(6).setConstant(kFreeBound);
    lower.tail(m).setConstant(settings.rho_min_n);
    upper.tail(m).setConstant(settings.rho_max_n);
    // The rho block of the cost is constant: written once.
    h.bottomRightCorner(m, m).diagonal().setConstant(settings.rho_weight + settings.rho_rate_weight);
    qp = make_solver();
    initialized = false;
  }

  bool side_active(int side) const { return (contact_set >> side) & 1; }

  std::unique_ptr<Solver> make_solver() const {
    auto solver = std::make_unique<Solver>(n, 6, 0, true);
    solver->settings.eps_abs = settings.eps_abs;
    solver->settings.eps_rel = 0.0;
    solver->settings.max_iter = settings.max_iter;
    solver->settings.initial_guess = proxsuite::proxqp::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
    solver->settings.verbose = false;
    solver->settings.compute_timings = false;
    return solver;
  }

  void reset() {
    // balance.StandingBalance.reset: the limiters and the ICP integral start over
    tasks.pelvis_orientation.reset();
    tasks.pelvis_height.reset();
    tasks.chest.reset();
    tasks.swing_limiter.reset();
    tasks.icp_feedback.reset();
    tasks.last_pelvis_z_acc = 0.0;
    tasks.swing_active = false;
    contact_set = -1;  // the next solve starts cold
    prev_vdot.setZero(nv);
    prev_rho.setZero(kRho);
    prev_solved = false;
    prev_residual = 0.0;
  }

  void copy_inputs(const SolveInput& in) {
    q = in.q;
    v = in.v;
    jac = in.task_jacobian;
    target = in.task_target;
    weight = in.task_weight;
    ag = in.centroidal_map;
    drift = in.centroidal_drift;
    points = in.contact_points;
    com = in.com;
    foot_jac = in.foot_jacobians;
    foot_positions = in.foot_positions;
  }

  // contacts.contact_wrench_matrix: column 4 p + j is [beta_j; (p - c) x beta_j].
  void assemble_wrench_matrix() {
    for (int p = 0; p < kPoints; ++p) {
      const Eigen::Vector3d r = points.row(p).transpose() - com;
      for (int j = 0; j < kBasisPerPoint; ++j) {
        const int col = kBasisPerPoint * p + j;
        const auto beta = basis.row(j);
        wrench_matrix.block<3, 1>(0, col) = beta.transpose();
        for (int k = 0; k < 3; ++k) {
          const int k1 = (k + 1) % 3, k2 = (k + 2) % 3;
          wrench_matrix(3 + k, col) = r(k1) * beta(k2) - r(k2) * beta(k1);
        }
      }
    }
  }

  // qp.joint_limit_acceleration_bounds, in the same order of operations.
  void joint_limit_bounds() {
    const double horizon = settings.joint_limit_horizon_s, a_max = settings.max_joint_acceleration;
    for (int i = 0; i < nv - 6; ++i) {
      const double vt = v(6 + i) * horizon;
      double lo = model.lowerPositionLimit(7 + i) - q(7 + i);
      double hi = model.upperPositionLimit(7 + i) - q(7 + i);
      lo = (lo - vt) * 2.0 / (horizon * horizon);
      hi = (hi - vt) * 2.0 / (horizon * horizon);
      lo = std::min(std::max(lo, -a_max), a_max);
      hi = std::min(std::max(hi, -a_max), a_max);
      lower(6 + i) = std::min(lo, hi);
      upper(6 + i) = std::max(lo, hi);
    }
  }

  SolveResult solve(const SolveInput& in) {
    const auto t0 = Clock::now();
    copy_inputs(in);
    select_contact_set(in.in_contact);
    const QPSettings& s = settings;
    // Cost: sum_i w_i |J_i vdot - p_i|^2 + w_vdot |vdot|^2 + w_rho |rho|^2 + w_drho |rho - rho_prev|^2
    weighted = jac.array().colwise() * weight.array();
    auto h_v = h.topLeftCorner(nv, nv);
    h_v.noalias() = weighted.transpose() * jac;
    h_v.diagonal().array() += s.vdot_weight;
    g.head(nv).noalias() = -(weighted.transpose() * target);
    // Newton-Euler: A vdot - Q rho = W_g - Adot v
    assemble_wrench_matrix();
    a_eq.leftCols(nv) = ag;
    for (int side = 0, col = nv; side < kSides; ++side) {
      if (!side_active(side)) continue;
      g.segment(col, kRhoPerFoot) = prev_rho.segment(side * kRhoPerFoot, kRhoPerFoot) * -s.rho_rate_weight;
      a_eq.middleCols(col, kRhoPerFoot) = -wrench_matrix.middleCols(side * kRhoPerFoot, kRhoPerFoot);
      col += kRhoPerFoot;
    }
    b_eq = gravity_wrench - drift;
    joint_limit_bounds();
    const auto t1 = Clock::now();

    SolveResult out;
    out.assembly_s = std::chrono::duration<double>(t1 - t0).count();
    bool solved = false;
    // The inputs are finite (checked at the boundary); products of finite numbers may still overflow.
    if (std::isfinite(h.sum() + g.sum() + a_eq.sum() + b_eq.sum())) {
      if (!initialized) {
        qp->init(h, g, a_eq, b_eq, proxsuite::nullopt, proxsuite::nullopt, proxsuite::nullopt, lower, upper);
        initialized = true;
      } else {
        qp->update(h, g, a_eq, b_eq, proxsuite::nullopt, proxsuite::nullopt, proxsuite::nullopt, lower, upper,
                   /*update_preconditioner=*/false);
      }
      qp->solve();
      const auto& info = qp->results.info;
      out.status = status_name(info.status);
      solved = info.status == proxsuite::proxqp::QPSolverOutput::PROXQP_SOLVED && std::isfinite(qp->results.x.sum());
      if (solved) {
        const auto& x = qp->results.x;
        prev_vdot = x.head(nv);
        prev_rho.setZero();
        for (int side = 0, col = nv; side < kSides; ++side) {
          if (!side_active(side)) continue;
          prev_rho.segment(side * kRhoPerFoot, kRhoPerFoot) = x.segment(col, kRhoPerFoot).cwiseMax(0.0);
          col += kRhoPerFoot;
        }
        const Eigen::Matrix<double, 6, 1> r = ag * prev_vdot - wrench_matrix * prev_rho - b_eq;
        prev_residual = std::sqrt(r.dot(r));
        out.iterations = static_cast<int>(info.iter);
      }
    } else {
      out.status = "NON_FINITE_PROBLEM";
    }
    out.solve_s = seconds_since(t1);
    if (!solved) {
      // A solver failure invalidates the warm start: start cold next time, reuse the previous solution.
      initialized = false;
      qp = make_solver();
      out.iterations = 0;
    }
    out.solved = solved;
    out.vdot = prev_vdot;
    out.rho = prev_rho;
    out.newton_euler_residual = prev_residual;

    const auto t2 = Clock::now();
    inverse_dynamics(out);
    out.inverse_dynamics_s = seconds_since(t2);
    return out;
  }

  // dynamics.inverse_dynamics with WholeBodyTerms.foot_wrenches: RNEA minus J_foot^T [f; torque about the
  // foot origin] of each foot's four point forces, plus the joints' viscous damping.
  void inverse_dynamics(SolveResult& out) {
    out.contact_forces.resize(kPoints, 3);
    for (int p = 0; p < kPoints; ++p) {
      const auto rho_p = out.rho.segment<kBasisPerPoint>(kBasisPerPoint * p);
      for (int k = 0; k < 3; ++k) {
        double f = 0.0;
        for (int j = 0; j < kBasisPerPoint; ++j) f += rho_p(j) * basis(j, k);
        out.contact_forces(p, k) = f;
      }
    }
    vdot_scratch = out.vdot;
    Eigen::VectorXd tau = pinocchio::rnea(model, data, q, v, vdot_scratch);
    for (int side = 0; side < kSides; ++side) {
      const auto origin = foot_positions.row(side);
      double fx = 0, fy = 0, fz = 0, tx = 0, ty = 0, tz = 0;
      for (int c = 0; c < kPointsPerFoot; ++c) {
        const int p = side * kPointsPerFoot + c;
        const double rx = points(p, 0) - origin(0), ry = points(p, 1) - origin(1), rz = points(p, 2) - origin(2);
        const double gx = out.contact_forces(p, 0), gy = out.contact_forces(p, 1), gz = out.contact_forces(p, 2);
        fx += gx; fy += gy; fz += gz;
        tx += ry * gz - rz * gy;
        ty += rz * gx - rx * gz;
        tz += rx * gy - ry * gx;
      }
      Eigen::Matrix<double, 6, 1> wrench;
      wrench << fx, fy, fz, tx, ty, tz;
      tau.noalias() -= foot_jac.middleRows<6>(6 * side).transpose() * wrench;
    }
    tau.tail(nv - 6).array() += model.damping.tail(nv - 6).array() * v.tail(nv - 6).array();
    out.joint_torque = tau.tail(nv - 6);
    out.base_residual = tau.head(6);
  }

  // ---- the per-tick tasks (balance.StandingBalance.tasks and walking.WalkingController.swing_task) ----
  using JacobianRows = decltype(std::declval<const RowMatrix&>().middleRows<6>(0));
  struct Frame {
    Vec3 position;
    Mat3 rotation;
    Vec6 velocity, drift;
    JacobianRows jacobian;
  };

  Frame frame(int f) const {
    return {terms.frame_positions.row(f).transpose(), terms.frame_rotations.middleRows<3>(3 * f),
            terms.frame_velocities.row(f).transpose(), terms.frame_drifts.row(f).transpose(),
            terms.frame_jacobians.middleRows<6>(6 * f)};
  }

  // tasks.spatial_task: rows [first, first + count) of J vdot = a_des - Jdot v.
  void add_spatial(const Frame& f, const Vec6& acc, const Vec6& weight, int first, int count) {
    TaskState& t = tasks;
    t.jacobian.middleRows(t.rows, count) = f.jacobian.middleRows(first, count);
    t.target.segment(t.rows, count) = (acc - f.drift).segment(first, count);
    t.weight.segment(t.rows, count) = weight.segment(first, count);
    t.rows += count;
  }

  // tasks.pd_acceleration: acc_ref + kp (pos_error) + kd (vel_error).
  static Vec3 pd(const PDGains& g, const Vec3& pos_error, const Vec3& vel_error, const Vec3& acc_ref) {
    return acc_ref + g.kp * pos_error + g.kd * vel_error;
  }

  void pelvis_task(const TickInput& in, const Frame& pelvis) {
    const TaskConfig& c = tasks.config;
    Eigen::VectorXd ang = pd(c.pelvis_orientation, rotation_error(in.pelvis_rotation_ref, pelvis.rotation),
                             -pelvis.velocity.tail<3>(), Vec3::Zero());
    tasks.pelvis_orientation.apply(ang, in.dt_s);
    const PDGains& g = c.pelvis_height;
    Eigen::VectorXd z(1);
    z(0) = in.pelvis_height_ref(2) + g.kp * (in.pelvis_height_ref(0) - pelvis.position(2)) +
           g.kd * (in.pelvis_height_ref(1) - pelvis.velocity(2));
    tasks.pelvis_height.apply(z, in.dt_s);
    tasks.last_pelvis_z_acc = z(0);
    Vec6 acc;
    acc << 0.0, 0.0, z(0), ang(0), ang(1), ang(2);
    add_spatial(pelvis, acc, c.pelvis_weight, 2, 4);
  }

  // balance._momentum_task: the ICP law over the support polygon of the feet in contact.
  void momentum_task(const TickInput& in, const RowMatrix& points, TickResult& out) {
    const TaskConfig& c = tasks.config;
    std::vector<Vec2> ground;
    for (int side = 0; side < kSides; ++side) {
      if (!in.in_contact[side]) continue;
      for (int k = 0; k < kPointsPerFoot; ++k) ground.emplace_back(points(side * kPointsPerFoot + k, 0), points(side * kPointsPerFoot + k, 1));
    }
    const SupportPolygon polygon = support_polygon(ground);
    const Vec3& com_pos = terms.com;
    out.icp = com_pos.head<2>() + terms.com_velocity.head<2>() / in.omega0;
    out.icp_des = in.icp_des;
    const IcpFeedbackResult r = tasks.icp_feedback.compute(polygon, out.icp, in.icp_des, in.icp_rate_des, in.omega0,
                                                           in.dt_s, in.icp_gains, c.support_margin_m);
    out.cmp_des = r.cmp_des;
    out.cmp_projected = r.projected;
    out.support_hull.resize(static_cast<Eigen::Index>(polygon.hull.size()), 2);
    for (std::size_t i = 0; i < polygon.hull.size(); ++i) out.support_hull.row(static_cast<Eigen::Index>(i)) = polygon.hull[i].transpose();
    // icp.linear_momentum_rate and the angular-momentum damping
    const double stiffness = std::pow(in.omega0, 2.0);
    Vec6 hdot;
    hdot << mass * (stiffness * (com_pos(0) - r.cmp_des(0))), mass * (stiffness * (com_pos(1) - r.cmp_des(1))),
        mass * tasks.last_pelvis_z_acc, terms.momentum.tail<3>() * -c.angular_momentum_kd;
    TaskState& t = tasks;
    t.jacobian.middleRows(t.rows, 6) = terms.centroidal_map;
    t.target.segment<6>(t.rows) = hdot - terms.centroidal_drift;
    t.weight.segment<6>(t.rows) = c.momentum_weight;
    t.rows += 6;
  }

  void chest_task(const TickInput& in, const Frame& chest) {
    const TaskConfig& c = tasks.config;
    Eigen::VectorXd ang = pd(c.chest_orientation, rotation_error(in.chest_rotation_ref, chest.rotation),
                             -chest.velocity.tail<3>(), Vec3::Zero());
    tasks.chest.apply(ang, in.dt_s);
    Vec6 acc;
    acc << 0.0, 0.0, 0.0, ang(0), ang(1), ang(2);
    add_spatial(chest, acc, c.chest_weight, 3, 3);
  }

  void posture_task(const TickInput& in) {
    const TaskConfig& c = tasks.config;
    TaskState& t = tasks;
    const auto n = static_cast<Eigen::Index>(c.posture_v_indices.size());
    t.jacobian.middleRows(t.rows, n).setZero();
    for (Eigen::Index i = 0; i < n; ++i) {
      const int iv = c.posture_v_indices[static_cast<std::size_t>(i)];
      t.jacobian(t.rows + i, iv) = 1.0;
      t.target(t.rows + i) = 0.0 + c.posture.kp * (in.posture_ref(i) - q(iv + 1)) + c.posture.kd * -v(iv);
      t.weight(t.rows + i) = in.posture_weight(i);
    }
    t.rows += static_cast<int>(n);
  }

  void swing_task(const TickInput& in) {
    const TaskConfig& c = tasks.config;
    const SwingReference ref = tasks.swing.evaluate(in.time_s - tasks.swing_start_time_s);
    const Frame foot = frame(2 + tasks.swing_side);
    const PDGains& g = c.swing_foot;
    const Vec3 lin = pd(g, ref.pos - foot.position, ref.vel - foot.velocity.head<3>(), ref.acc);
    const Vec3 ang = pd(g, rotation_error(ref.rot, foot.rotation), ref.omega - foot.velocity.tail<3>(), ref.omegadot);
    Eigen::VectorXd acc(6);
    acc << lin, ang;
    tasks.swing_limiter.apply(acc, in.dt_s);
    add_spatial(foot, acc, c.swing_weight, 0, 6);
  }

  TickResult tick(const TickInput& in) {
    if (!tasks.configured) throw std::invalid_argument("tick before configure_tasks");
    const TaskConfig& c = tasks.config;
    if (terms_frame_ids.size() < 4 || !std::equal(c.balance_frames, c.balance_frames + 4, terms_frame_ids.begin())) {
      throw std::invalid_argument("tick needs terms() of the balance frames (pelvis, chest, l_foot, r_foot) first");
    }
    if (in.in_contact[0] == false && in.in_contact[1] == false) throw std::invalid_argument("tick with no foot in contact");
    const auto t0 = Clock::now();
    const Frame pelvis = frame(0), chest = frame(1);
    const Frame feet[kSides] = {frame(2), frame(3)};
    RowMatrix points(kPoints, 3), foot_positions(kSides, 3), foot_jacobians(6 * kSides, nv);
    for (int side = 0; side < kSides; ++side) {
      const Frame& f = feet[side];
      for (int k = 0; k < kPointsPerFoot; ++k) {
        const int p = side * kPointsPerFoot + k;
        const auto corner = c.sole_corners_in_foot.row(p);
        for (int i = 0; i < 3; ++i) {
          points(p, i) = (corner(0) * f.rotation(i, 0) + corner(1) * f.rotation(i, 1) + corner(2) * f.rotation(i, 2)) + f.position(i);
        }
      }
      foot_positions.row(side) = f.position.transpose();
      foot_jacobians.middleRows<6>(6 * side) = f.jacobian;
    }
    const auto extra = static_cast<int>(in.extra_jacobian.rows());
    const int max_rows = 4 + 6 + 3 + 6 * kSides + static_cast<int>(c.posture_v_indices.size()) + extra + 6;
    TaskState& t = tasks;
    t.jacobian.resize(max_rows, nv);
    t.target.resize(max_rows);
    t.weight.resize(max_rows);
    t.rows = 0;
    TickResult out;
    // balance.StandingBalance.tasks' order: pelvis (first: the momentum task uses its height acceleration),
    // momentum, chest, feet in contact, posture; then the goals' rows, then the swing foot.
    pelvis_task(in, pelvis);
    momentum_task(in, points, out);
    if (in.chest_orientation_task) chest_task(in, chest);
    for (int side = 0; side < kSides; ++side) {
      if (!in.in_contact[side]) continue;
      const Vec6 acc = -c.foot_hold_kd * feet[side].velocity;
      add_spatial(feet[side], acc, c.foot_weight, 0, 6);
    }
    posture_task(in);
    if (extra > 0) {
      t.jacobian.middleRows(t.rows, extra) = in.extra_jacobian;
      t.target.segment(t.rows, extra) = in.extra_target;
      t.weight.segment(t.rows, extra) = in.extra_weight;
      t.rows += extra;
    }
    if (t.swing_active) swing_task(in);
    t.jacobian.conservativeResize(t.rows, nv);
    t.target.conservativeResize(t.rows);
    t.weight.conservativeResize(t.rows);
    out.tasks_s = seconds_since(t0);
    const SolveInput solve_input{
        ConstVecMap(q.data(), q.size()), ConstVecMap(v.data(), v.size()), ConstRowMap(t.jacobian.data(), t.rows, nv),
        ConstVecMap(t.target.data(), t.rows), ConstVecMap(t.weight.data(), t.rows),
        ConstRowMap(terms.centroidal_map.data(), 6, nv), ConstVecMap(terms.centroidal_drift.data(), 6),
        ConstRowMap(points.data(), kPoints, 3), ConstVecMap(terms.com.data(), 3), {in.in_contact[0], in.in_contact[1]},
        ConstRowMap(foot_jacobians.data(), 6 * kSides, nv), ConstRowMap(foot_positions.data(), kSides, 3)};
    out.solution = solve(solve_input);
    return out;
  }
};

// The four passes of dynamics.compute_terms, in its order.
TermsResult WholeBodyCore::terms(const ConstVecMap& q_in, const ConstVecMap& v_in, const std::vector<int>& ids) {
  Impl& c = *impl_;
  const auto& model = c.model;
  auto& data = c.data;
  c.q = q_in;
  c.v = v_in;
  c.vdot_scratch.setZero(c.nv);
  pinocchio::computeCentroidalMap(model, data, c.q);  // placements, the joint Jacobians data.J and Ag
  pinocchio::forwardKinematics(model, data, c.q, c.v, c.vdot_scratch);  // velocities; accelerations at vdot = 0
  pinocchio::updateFramePlacements(model, data);
  pinocchio::computeCentroidalMomentumTimeVariation(model, data);  // hg, com[0], dhg = Adot v
  constexpr auto lwa = pinocchio::LOCAL_WORLD_ALIGNED;
  const auto count = static_cast<Eigen::Index>(ids.size());
  TermsResult out;
  out.com = data.com[0];
  out.momentum = data.hg.toVector();
  out.com_velocity = out.momentum.head<3>() / c.mass;
  out.centroidal_map = data.Ag;
  out.centroidal_drift = data.dhg.toVector();
  out.frame_positions.resize(count, 3);
  out.frame_rotations.resize(3 * count, 3);
  out.frame_velocities.resize(count, 6);
  out.frame_jacobians.setZero(6 * count, c.nv);
  out.frame_drifts.resize(count, 6);
  pinocchio::Data::Matrix6x jacobian(6, c.nv);
  for (Eigen::Index f = 0; f < count; ++f) {
    const auto id = static_cast<pinocchio::FrameIndex>(ids[f]);
    out.frame_positions.row(f) = data.oMf[id].translation().transpose();
    out.frame_rotations.middleRows<3>(3 * f) = data.oMf[id].rotation();
    out.frame_velocities.row(f) = pinocchio::getFrameVelocity(model, data, id, lwa).toVector().transpose();
    jacobian.setZero();
    pinocchio::getFrameJacobian(model, data, id, lwa, jacobian);
    out.frame_jacobians.middleRows<6>(6 * f) = jacobian;
    out.frame_drifts.row(f) = pinocchio::getFrameClassicalAcceleration(model, data, id, lwa).toVector().transpose();
  }
  c.terms = out;  // what tick() evaluates the tasks on
  c.terms_frame_ids = ids;
  return out;
}

int WholeBodyCore::frame_id(const std::string& name) const {
  const auto it = impl_->frame_ids.find(name);
  return it == impl_->frame_ids.end() ? -1 : it->second;
}

WholeBodyCore::WholeBodyCore(const std::string& mjcf_path, const QPSettings& settings, double friction_coefficient)
    : impl_(std::make_unique<Impl>(mjcf_path, settings, friction_coefficient)) {}

WholeBodyCore::~WholeBodyCore() = default;

void WholeBodyCore::reset() { impl_->reset(); }

void WholeBodyCore::configure_tasks(const TaskConfig& config) {
  TaskState& t = impl_->tasks;
  for (int iv : config.posture_v_indices) {
    if (iv < 6 || iv >= impl_->nv) throw std::invalid_argument("posture_v_indices must index joints (6 <= i < nv)");
  }
  t.config = config;
  t.pelvis_orientation = AccelerationLimiter(3, config.pelvis_orientation.max_acceleration, config.pelvis_orientation.max_jerk);
  t.pelvis_height = AccelerationLimiter(1, config.pelvis_height.max_acceleration, config.pelvis_height.max_jerk);
  t.chest = AccelerationLimiter(3, config.chest_orientation.max_acceleration, config.chest_orientation.max_jerk);
  t.swing_limiter = AccelerationLimiter(6, config.swing_foot.max_acceleration, config.swing_foot.max_jerk);
  t.configured = true;
  reset();
}

bool WholeBodyCore::tasks_configured() const { return impl_->tasks.configured; }
const TaskConfig& WholeBodyCore::task_config() const { return impl_->tasks.config; }
int WholeBodyCore::posture_size() const { return static_cast<int>(impl_->tasks.config.posture_v_indices.size()); }

void WholeBodyCore::set_swing(int side, const SwingTrajectory& trajectory, double start_time_s, bool reset_limiter) {
  if (side < 0 || side >= kSides) throw std::invalid_argument("swing side must be 0 (l) or 1 (r)");
  TaskState& t = impl_->tasks;
  t.swing = trajectory;
  t.swing_side = side;
  t.swing_start_time_s = start_time_s;
  t.swing_active = true;
  if (reset_limiter) t.swing_limiter.reset();
}

void WholeBodyCore::clear_swing() { impl_->tasks.swing_active = false; }

TickResult WholeBodyCore::tick(const TickInput& in) { return impl_->tick(in); }
const RowMatrix& WholeBodyCore::last_task_jacobian() const { return impl_->tasks.jacobian; }
const Eigen::VectorXd& WholeBodyCore::last_task_target() const { return impl_->tasks.target; }
const Eigen::VectorXd& WholeBodyCore::last_task_weight() const { return impl_->tasks.weight; }

SolveResult WholeBodyCore::solve(const SolveInput& in) { return impl_->solve(in); }

int WholeBodyCore::nq() const { return impl_->model.nq; }
int WholeBodyCore::nv() const { return impl_->model.nv; }
double WholeBodyCore::total_mass() const { return impl_->mass; }
const std::vector<std::string>& WholeBodyCore::joint_names() const { return impl_->joint_names; }
Eigen::VectorXd WholeBodyCore::position_lower() const { return impl_->model.lowerPositionLimit.tail(impl_->nv - 6); }
Eigen::VectorXd WholeBodyCore::position_upper() const { return impl_->model.upperPositionLimit.tail(impl_->nv - 6); }
RowMatrix WholeBodyCore::friction_basis() const { return impl_->basis; }
const QPSettings& WholeBodyCore::settings() const { return impl_->settings; }
double WholeBodyCore::friction_coefficient() const { return impl_->mu; }

}  // namespace atlas_core
