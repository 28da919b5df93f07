// walking_tick.hpp: a walking QP tick in one call, as the Python controller runs it over the compiled stages.
// Each function names the Python it follows; the order of the floating-point operations is that code's.
#include "walking_tick.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>

namespace atlas_core {

namespace {

using Clock = std::chrono::steady_clock;

// Python's min(max(value, 0.0), 1.0): max keeps its first argument unless the second is larger, min unless
// the second is smaller.
double clip01(double value) {
  const double m = 0.0 > value ? 0.0 : value;
  return 1.0 < m ? 1.0 : m;
}

// Python's max(value, 0.0).
double at_least_zero(double value) { return 0.0 > value ? 0.0 : value; }

// Within this distance of a threshold the trigger's decision is Python's: its math.hypot and libm's may
// differ in the last bit (the excess is a few centimetres; a last bit of it is about 1e-17 m).
constexpr double kTriggerBand_m = 1e-12;

bool near(double a, double b) { return std::fabs(a - b) <= kTriggerBand_m; }

double seconds_between(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

int call_qp_tick(void* self, const double* readings, double* torque, atlas_tick::QpTickLog* log, char* message,
                 int message_size) {
  return call_with_codes([&] { return static_cast<WalkingTickCore*>(self)->loop_tick(readings, torque, *log); },
                         message, message_size);
}

}  // namespace

double py_pow(double x, double y) {
  volatile double exponent = y;  // a run-time exponent: the compiler cannot fold pow(x, 2.0) into x * x
  return std::pow(x, exponent);
}

std::pair<Vec2, Vec2> cubic_hermite(const Vec2& p0, const Vec2& v0, const Vec2& p1, const Vec2& v1, double duration,
                                    double tau) {
  if (duration <= 0.0) return {p1, v1};
  const double x = clip01(tau / duration);
  const double x2 = py_pow(x, 2.0), x3 = py_pow(x, 3.0);
  const double h00 = 2.0 * x3 - 3.0 * x2 + 1.0, h10 = x3 - 2.0 * x2 + x, h01 = -2.0 * x3 + 3.0 * x2, h11 = x3 - x2;
  const double d00 = 6.0 * x2 - 6.0 * x, d10 = 3.0 * x2 - 4.0 * x + 1.0, d01 = -6.0 * x2 + 6.0 * x;
  const double d11 = 3.0 * x2 - 2.0 * x;
  const double h10d = h10 * duration, h11d = h11 * duration;
  Vec2 pos, rate;
  for (int i = 0; i < 2; ++i) {
    const double a = p0(i), b = v0(i), c = p1(i), d = v1(i);
    pos(i) = h00 * a + h10d * b + h01 * c + h11d * d;
    rate(i) = (d00 * a + d01 * c) / duration + d10 * b + d11 * d;
  }
  return {pos, rate};
}

Vec3 minimum_jerk_profile(double duration, double t) {
  if (duration == 0.0) return Vec3(1.0, 0.0, 0.0);
  const double x = clip01(t / duration);
  const double s = py_pow(x, 3.0) * (10.0 + x * (-15.0 + 6.0 * x));
  const double s_dot = 30.0 * py_pow(x, 2.0) * py_pow(1.0 - x, 2.0) / duration;
  const double s_ddot = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / py_pow(duration, 2.0);
  return Vec3(s, s_dot, s_ddot);
}

WalkingTickCore::WalkingTickCore(ControllerTick& tick, StateEstimatorCore& estimator, JointServoCore& servo,
                                 WholeBodyCore& whole_body)
    : tick_(tick), estimator_(estimator), servo_(servo), whole_body_(whole_body) {
  if (estimator.nv() != whole_body.nv() || servo.joints() != whole_body.nv() - 6) {
    throw std::invalid_argument("the walking tick's estimator, servo and whole-body core must share the model");
  }
}

void WalkingTickCore::arm(const WalkingTickPlan& plan, const StepTriggerState& trigger) {
  if (!whole_body_.tasks_configured()) throw std::invalid_argument("arm before configure_tasks");
  if (plan.tick.posture_ref.size() != whole_body_.posture_size() || plan.tick.posture_weight.size() != whole_body_.posture_size()) {
    throw std::invalid_argument("posture_ref and posture_weight must have one value per posture joint");
  }
  if (plan.swing_side < 0 || plan.swing_side > 1) throw std::invalid_argument("swing_side must be 0 (l) or 1 (r)");
  if (plan.tick.extra_jacobian.rows() != 0) throw std::invalid_argument("the walking tick has no goals' rows");
  plan_ = plan;
  trigger_ = trigger;
  trigger_.updated = false;
  armed_ = true;
}

// walking.WalkingController.update's transitions: a transfer's end, a touchdown (loaded or forced).
bool WalkingTickCore::is_event(double time_s, const Eigen::VectorXd& load) const {
  const WalkingTickPlan& p = plan_;
  if (p.standing) return false;
  if (!p.swing) return time_s - p.state_start_time_s >= p.transfer_duration_s - 1e-9;
  const double elapsed = time_s - p.state_start_time_s;
  const double duration = p.planned_end_time_s - p.state_start_time_s;
  const bool loaded = load(p.swing_side) >= p.touchdown_load_n;
  if (loaded && elapsed >= p.min_swing_fraction * duration) return true;
  return time_s >= p.planned_end_time_s + p.max_late_s;
}

// walking._maybe_adjust_step: the trigger on the ICP's error from the last tick's plan, the swing's time left.
bool WalkingTickCore::update_trigger(double time_s, const Vec2& icp, StepTriggerState& next, bool& fires) const {
  const WalkingTickPlan& p = plan_;
  const double ex = icp(0) - p.icp_des_previous(0), ey = icp(1) - p.icp_des_previous(1);
  return trigger_step(time_s, p.steps_taken, ex, ey, at_least_zero(p.planned_end_time_s - time_s), next, fires);
}

// step_adjustment.StepAdjustmentTrigger.update.
bool WalkingTickCore::trigger_step(double time_s, long index, double ex, double ey, double remaining_s,
                                   StepTriggerState& next, bool& fires) const {
  const double omega0 = plan_.tick.omega0;
  if (!(std::isfinite(ex) && std::isfinite(ey))) return false;  // Python raises
  next = trigger_;
  if (index != next.swing) {
    next.swing = index;
    next.error_x = ex;
    next.error_y = ey;
  } else {
    const double dt = time_s - next.last_time_s;
    if (!(dt >= 0.0)) return false;  // Python raises
    const double a = 1.0 - std::exp(-2.0 * M_PI * next.filter_break_frequency_hz * dt);
    const double fx = next.error_x, fy = next.error_y;
    next.error_x = fx + a * (ex - fx);
    next.error_y = fy + a * (ey - fy);
  }
  next.has_last_time = true;
  next.last_time_s = time_s;
  next.updated = true;
  next.last_remaining_s = remaining_s;
  const double growth = std::exp(omega0 * remaining_s);
  const double excess = growth * std::hypot(next.error_x, next.error_y) - (growth - 1.0) * next.cmp_authority_m;
  const double release = next.release_fraction * next.threshold_m;
  if (near(excess, release) || near(excess, next.threshold_m)) return false;
  if (next.recovering && excess < release) next.recovering = false;
  fires = !(next.fired_swing == index || !(excess > (next.recovering ? release : next.threshold_m)));
  return true;
}

// capture_step.CaptureStep.fires with _support's cached polygon and _offset_from_reach.
bool WalkingTickCore::capture_check(double time_s, const TermsResult& terms, StepTriggerState& next) const {
  const CaptureCheck& c = plan_.capture;
  // the marks: the first and last sole corners of each foot (dynamics.SoleCorners: corners R^T + p), xy
  const TaskConfig& config = whole_body_.task_config();
  double moved = 0.0;
  for (int side = 0; side < kSides; ++side) {
    const int f = 2 + side;  // the balance frames: pelvis, chest, l_foot, r_foot
    const auto rotation = terms.frame_rotations.middleRows<3>(3 * f);
    for (int end = 0; end < 2; ++end) {
      const auto corner = config.sole_corners_in_foot.row(side * kPointsPerFoot + (end == 0 ? 0 : kPointsPerFoot - 1));
      for (int i = 0; i < 2; ++i) {
        const double world = corner(0) * rotation(i, 0) + corner(1) * rotation(i, 1) + corner(2) * rotation(i, 2) +
                             terms.frame_positions(f, i);
        moved = std::max(moved, std::fabs(world - c.marks[4 * side + 2 * end + i]));
      }
    }
  }
  // (these corners may differ from numpy's matrix product in the last bit: near the threshold, Python decides)
  if (moved > c.reuse_m || std::fabs(moved - c.reuse_m) <= kTriggerBand_m) return false;
  const double omega0 = plan_.tick.omega0;
  const double x = terms.com(0) + terms.com_velocity(0) / omega0, y = terms.com(1) + terms.com_velocity(1) / omega0;
  if (c.planes.empty()) return false;
  for (const Eigen::Vector3d& plane : c.planes) {
    if (!(plane(0) * x + plane(1) * y - plane(2) >= 0.0)) return false;  // outside the reach: Python projects
  }
  bool fires = false;
  return trigger_step(time_s, c.trigger_index, 0.0, 0.0, c.horizon_s, next, fires) && !fires;
}

// walking.WalkingController.desired_icp through icp.icp_from_preview.
void WalkingTickCore::desired_icp(double time_s, double omega0, Vec2& icp_des, Vec2& icp_rate_des) const {
  const WalkingTickPlan& p = plan_;
  if (p.standing) {
    icp_des = p.standing_icp_des;
    icp_rate_des = Vec2::Zero();
    return;
  }
  if (!p.swing) {
    const auto r = cubic_hermite(p.transfer_start_icp, p.transfer_start_rate, p.transfer_end_icp, p.transfer_end_rate,
                                 p.transfer_duration_s, time_s - p.state_start_time_s);
    icp_des = r.first;
    icp_rate_des = r.second;
    return;
  }
  // icp._first_segment, remaining + half the transfer before the first segment's end
  const double half_transfer = 0.5 * p.transfer_duration_s;
  const double duration = at_least_zero(p.planned_end_time_s - time_s) + half_transfer;
  const double decay = std::exp(-omega0 * duration);
  const double cx = p.first_cmp(0), cy = p.first_cmp(1);
  const double x = cx + decay * (p.first_segment_end(0) - cx), y = cy + decay * (p.first_segment_end(1) - cy);
  icp_des = Vec2(x, y);
  icp_rate_des = Vec2(omega0 * (x - cx), omega0 * (y - cy));
}

// balance.StandingBalance._pelvis_height_reference: (z, zdot, zddot).
Vec3 WalkingTickCore::pelvis_height_reference(double time_s) const {
  const WalkingTickPlan& p = plan_;
  const Vec3 s = minimum_jerk_profile(p.height_duration_s, time_s - p.height_t0_s);
  const double delta = p.height_goal_m - p.height_start_m;
  return Vec3(p.height_start_m + s(0) * delta, s(1) * delta, s(2) * delta);
}

WalkingTickResult WalkingTickCore::tick(double time_s) {
  if (!armed_) throw std::logic_error("WalkingTickCore.tick before arm");
  if (!std::isfinite(time_s)) throw std::invalid_argument("time_s must be finite");
  WalkingTickResult out;
  out.q = estimator_.q();
  out.v = estimator_.v();
  armed_ = false;  // until this tick is done: any exit below is an event
  if (!(out.q.allFinite() && out.v.allFinite())) return out;
  const auto t0 = Clock::now();
  out.terms = whole_body_.terms(ConstVecMap(out.q.data(), out.q.size()), ConstVecMap(out.v.data(), out.v.size()),
                                plan_.frame_ids);
  out.terms_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const Eigen::Vector2d load(estimator_.load[0], estimator_.load[1]);
  if (is_event(time_s, load)) return out;
  StepTriggerState next = trigger_;
  if (plan_.standing && plan_.capture.active && !capture_check(time_s, out.terms, next)) return out;
  if (!plan_.standing && plan_.swing && plan_.trigger_active) {
    const double omega0 = plan_.tick.omega0;
    const Vec2 icp(out.terms.com(0) + out.terms.com_velocity(0) / omega0,
                   out.terms.com(1) + out.terms.com_velocity(1) / omega0);
    bool fires = false;
    if (!update_trigger(time_s, icp, next, fires) || fires) return out;
  }
  TickInput& in = plan_.tick;
  in.time_s = time_s;
  desired_icp(time_s, in.omega0, in.icp_des, out.icp_rate_des);
  in.icp_rate_des = out.icp_rate_des;
  in.pelvis_height_ref = pelvis_height_reference(time_s);
  if (!(in.icp_des.allFinite() && in.icp_rate_des.allFinite() && in.pelvis_height_ref.allFinite())) return out;
  out.tick = whole_body_.tick(in);
  const SolveResult& sol = out.tick.solution;
  servo_.set_reference(tick_.joint_position(), tick_.joint_velocity(), sol.vdot.tail(sol.vdot.size() - 6),
                       sol.joint_torque);
  trigger_ = next;
  plan_.icp_des_previous = in.icp_des;
  out.ticked = true;
  armed_ = true;
  return out;
}

int WalkingTickCore::loop_tick(const double* readings, double* torque, atlas_tick::QpTickLog& log) {
  if (!armed_) return atlas_tick::kNotArmed;
  const auto t0 = Clock::now();
  tick_.sense(readings);
  const auto t_sensed = Clock::now();
  sense_s_ = seconds_between(t0, t_sensed);
  WalkingTickResult r = tick(readings[atlas_tick::kTime]);
  if (!r.ticked) return atlas_tick::kEvent;
  r.sense_s = sense_s_;
  r.total_s = seconds_between(t0, Clock::now());
  log.time_s = readings[atlas_tick::kTime];
  for (int i = 0; i < 2; ++i) {
    log.icp[i] = r.tick.icp(i);
    log.icp_des[i] = r.tick.icp_des(i);
  }
  if (!r.tick.solution.solved) {
    failed_ = std::move(r);
    return atlas_tick::kToRecord;
  }
  last_ = std::move(r);
  tick_.actuate(torque);
  return atlas_tick::kTicked;
}

atlas_tick::ControllerQpTickApi WalkingTickCore::api() {
  return atlas_tick::ControllerQpTickApi{atlas_tick::kApiVersion, this, &call_qp_tick};
}

}  // namespace atlas_core
