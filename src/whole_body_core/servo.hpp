// The 1 kHz joint servo of atlas_env.controller.joint_servo.JointServo (its __call__), operation for operation
// on the same elementwise arithmetic, so that both give the same torques bit for bit. Python keeps the
// configuration (the loops' modes, folded into the gains) and calls set_gains when they change.
#pragma once

#include <Eigen/Core>

namespace atlas_core {

struct ServoGains {  // per joint, zero where a loop is off (JointServo._set_torque_only)
  Eigen::VectorXd k_q_p, k_q_i, k_vel_err, k_ff_qd, k_tau_p, k_tau_i;
  bool viscous_feed_forward = false, torque_integral = false, hybrid = true;
  double integral_limit_nm = 20.0;
};

class JointServoCore {
 public:
  explicit JointServoCore(int joints);
  int joints() const { return n_; }
  void set_gains(const ServoGains& gains);
  void reset();  // no reference, integrals zero
  void zero_position_integral(const Eigen::Ref<const Eigen::Matrix<bool, Eigen::Dynamic, 1>>& where);
  // A new QP solution; the desired state starts from the measured one the first time only.
  void set_reference(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qd,
                     const Eigen::Ref<const Eigen::VectorXd>& qdd_des, const Eigen::Ref<const Eigen::VectorXd>& tau_ff);
  bool has_reference() const { return has_reference_; }
  // One tick: the torque command (before the effort limits).
  Eigen::VectorXd step(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qd,
                       const Eigen::Ref<const Eigen::VectorXd>& tau_measured, double dt_s, double velocity_leak,
                       double position_leak);

  Eigen::VectorXd q_des, qd_des, qdd_des, tau_ff, tau_int, q_int;

 private:
  int n_;
  bool has_reference_ = false;
  ServoGains gains_;
};

}  // namespace atlas_core
