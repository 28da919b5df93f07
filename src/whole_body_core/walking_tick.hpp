// A walking QP tick in one call: AtlasController._qp_tick over the compiled stages while the walk follows its
// plan in a transfer or a swing, operation for operation, so the same torques bit for bit
// (tests/test_walking_tick.py). Python keeps every decision: it arms this core after each of its own QP ticks
// with what stays constant until the walk's next event (the phase, the ICP plan's preview, the references),
// and this core hands each tick back to Python, before changing anything, when that tick holds an event: the
// transfer's end, a touchdown (loaded or forced), the step adjustment's trigger firing (or too close to its
// threshold to decide without Python's own arithmetic), or a non-finite estimate.
#pragma once

#include "estimator.hpp"
#include "controller_tick.hpp"
#include "servo.hpp"
#include "whole_body_core.hpp"

#include <Eigen/Core>

#include <vector>

namespace atlas_core {

// step_adjustment.StepAdjustmentTrigger: its settings and state (swing < 0: Python's None).
struct StepTriggerState {
  double threshold_m = 0.04, cmp_authority_m = 0.03, filter_break_frequency_hz = 10.0, release_fraction = 0.5;
  long swing = -1, fired_swing = -1;
  double error_x = 0.0, error_y = 0.0;
  bool has_last_time = false;
  double last_time_s = 0.0;
  bool recovering = false;
  // The inputs of the last update run here (for Python to recompute excess_m with its own hypot).
  bool updated = false;
  double last_remaining_s = 0.0;
};

// Standing: capture_step.CaptureStep.fires while the ICP stays inside the CMP's reach (the soles' polygon,
// cached by Python, shrunk by the margin), where its offset from the reach is exactly zero.
struct CaptureCheck {
  bool active = false;  // the capture step is on
  std::vector<Eigen::Vector3d> planes;  // (nx, ny, b): inside iff nx x + ny y - b >= 0 for each
  double marks[8] = {0, 0, 0, 0, 0, 0, 0, 0};  // the soles' corners the polygon was built at (Python's _support)
  double reuse_m = 0.0;  // the polygon is rebuilt (by Python) when a mark moved more than this
  long trigger_index = 0;
  double horizon_s = 0.0;  // the trigger's prediction horizon
};

// What stays constant from one of Python's QP ticks to the walk's next event.
struct WalkingTickPlan {
  bool standing = false;  // standing balance (the capture step's check), not a walk
  bool swing = false;  // false: a transfer
  int swing_side = 0;  // 0 = l, 1 = r
  double state_start_time_s = 0.0, planned_end_time_s = 0.0;  // the swing's planned touchdown
  double transfer_duration_s = 0.0;  // walking.step_timing's (the swing's duration is in the ICP plan's points)
  // Touchdown: the swing foot's estimated load at least touchdown_load_n after min_swing_fraction of the swing,
  // or max_late_s after its planned end.
  double touchdown_load_n = 0.0, min_swing_fraction = 0.0, max_late_s = 0.0;
  // The ICP plan (icp.icp_from_preview): in a swing the first segment (first_cmp, first_segment_end); in a
  // transfer the Hermite from transfer_start to transfer_end (its end computed by Python from the preview).
  Vec2 first_cmp = Vec2::Zero(), first_segment_end = Vec2::Zero();
  Vec2 transfer_start_icp = Vec2::Zero(), transfer_start_rate = Vec2::Zero();
  Vec2 transfer_end_icp = Vec2::Zero(), transfer_end_rate = Vec2::Zero();
  // walking._maybe_adjust_step runs the trigger (a swing not adjusted yet, no capture step's timing)
  bool trigger_active = false;
  long steps_taken = 0;
  Vec2 icp_des_previous = Vec2::Zero();  // the last tick's plan (walking.icp_des), the trigger's reference
  // balance: the pelvis height's move (balance._height_move: start, goal, duration, t0)
  double height_start_m = 0.0, height_goal_m = 0.0, height_duration_s = 0.0, height_t0_s = 0.0;
  CaptureCheck capture;  // standing
  Vec2 standing_icp_des = Vec2::Zero();  // standing: balance's set point (the rate is zero)
  // The rest of WholeBodyCore.tick's input (icp_des, icp_rate_des, pelvis_height_ref and time_s per tick).
  TickInput tick;
  std::vector<int> frame_ids;  // the balance frames of terms()
};

struct WalkingTickResult {
  bool ticked = false;  // false: an event; nothing but the core's terms changed, Python runs this QP tick
  TickResult tick;
  TermsResult terms;
  Eigen::VectorXd q, v;  // the estimate the terms came from
  Vec2 icp_rate_des = Vec2::Zero();
  double terms_s = 0.0;
  // loop_tick's wall seconds: the readings' sense (the estimator), and its whole QP tick but the servo's torque
  double sense_s = 0.0, total_s = 0.0;
};

class WalkingTickCore {
 public:
  WalkingTickCore(ControllerTick& tick, StateEstimatorCore& estimator, JointServoCore& servo, WholeBodyCore& whole_body);
  void arm(const WalkingTickPlan& plan, const StepTriggerState& trigger);
  void disarm() { armed_ = false; }
  bool armed() const { return armed_; }
  // One QP tick at time_s after ControllerTick::sense: the estimate, the terms, walking's checks, the ICP plan,
  // the core's tasks, QP and inverse dynamics, and the servo's new reference. An event disarms.
  WalkingTickResult tick(double time_s);
  const StepTriggerState& trigger() const { return trigger_; }
  // A whole QP tick from readings, for a physics loop (controller_tick_api.hpp's qp_tick codes): the
  // ControllerTick's sense, tick, then its actuate into torque (kJoints) with the ICPs in log. kEvent: sensed,
  // no more; kToRecord: the QP's solve failed, all done but the actuate (Python records the failure first).
  // The ticked result is kept as last_result(), or failed_result() for kToRecord. Throws as sense does on bad
  // readings.
  int loop_tick(const double* readings, double* torque, atlas_tick::QpTickLog& log);
  const WalkingTickResult& last_result() const { return last_; }
  const WalkingTickResult& failed_result() const { return failed_; }
  double loop_sense_s() const { return sense_s_; }  // the wall seconds of loop_tick's last sense
  atlas_tick::ControllerQpTickApi api();

 private:
  bool is_event(double time_s, const Eigen::VectorXd& load) const;
  // The trigger's update on the tick's ICP error; false: no decision here (an event). fires: it would fire.
  bool update_trigger(double time_s, const Vec2& icp, StepTriggerState& next, bool& fires) const;
  // The trigger's update on error (ex, ey) of swing index, remaining_s ahead: false: no decision here.
  bool trigger_step(double time_s, long index, double ex, double ey, double remaining_s, StepTriggerState& next,
                    bool& fires) const;
  // Standing: false when the capture step's check needs Python (the ICP outside the reach, a sole moved enough
  // to rebuild the polygon, the trigger firing or too close to its threshold).
  bool capture_check(double time_s, const TermsResult& terms, StepTriggerState& next) const;
  void desired_icp(double time_s, double omega0, Vec2& icp_des, Vec2& icp_rate_des) const;
  Vec3 pelvis_height_reference(double time_s) const;

  ControllerTick& tick_;
  StateEstimatorCore& estimator_;
  JointServoCore& servo_;
  WholeBodyCore& whole_body_;
  WalkingTickPlan plan_;
  StepTriggerState trigger_;
  bool armed_ = false;
  WalkingTickResult last_, failed_;
  double sense_s_ = 0.0;
};

// Python's float ** float (libm's pow at run time, never folded into multiplications by the compiler).
double py_pow(double x, double y);
// icp.cubic_hermite in floats, element by element: (position, rate).
std::pair<Vec2, Vec2> cubic_hermite(const Vec2& p0, const Vec2& v0, const Vec2& p1, const Vec2& v1, double duration,
                                    double tau);
// trajectories.minimum_jerk_profile: (s, s_dot, s_ddot).
Vec3 minimum_jerk_profile(double duration, double t);

}  // namespace atlas_core
