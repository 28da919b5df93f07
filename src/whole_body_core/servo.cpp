// joint_servo.JointServo.__call__ in C++ (servo.hpp): the same elementwise operations in the same order.
#include "servo.hpp"

#include <algorithm>
#include <stdexcept>

namespace atlas_core {

namespace {

// JointServo._leaky_integrate: desired <- measured + leak (desired + rate dt - measured)
void leaky_integrate(Eigen::VectorXd& desired, const Eigen::VectorXd& rate, const Eigen::Ref<const Eigen::VectorXd>& measured,
                     double leak, double dt_s) {
  for (Eigen::Index i = 0; i < desired.size(); ++i) {
    double t = rate(i) * dt_s;
    t += desired(i);
    t -= measured(i);
    t *= leak;
    desired(i) = measured(i) + t;
  }
}

void clip(Eigen::VectorXd& x, double limit) {
  for (Eigen::Index i = 0; i < x.size(); ++i) x(i) = std::min(std::max(x(i), -limit), limit);
}

}  // namespace

JointServoCore::JointServoCore(int joints) : n_(joints) {
  if (joints < 1) throw std::invalid_argument("joints must be positive");
  reset();
}

void JointServoCore::set_gains(const ServoGains& gains) {
  for (const Eigen::VectorXd* k : {&gains.k_q_p, &gains.k_q_i, &gains.k_vel_err, &gains.k_ff_qd, &gains.k_tau_p, &gains.k_tau_i}) {
    if (k->size() != n_) throw std::invalid_argument("servo gains must have one value per joint");
  }
  gains_ = gains;
}

void JointServoCore::reset() {
  has_reference_ = false;
  q_des.setZero(n_);
  qd_des.setZero(n_);
  qdd_des.setZero(n_);
  tau_ff.setZero(n_);
  tau_int.setZero(n_);
  q_int.setZero(n_);
}

void JointServoCore::zero_position_integral(const Eigen::Ref<const Eigen::Matrix<bool, Eigen::Dynamic, 1>>& where) {
  for (Eigen::Index i = 0; i < n_; ++i) {
    if (where(i)) q_int(i) = 0.0;
  }
}

void JointServoCore::set_reference(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qd,
                                   const Eigen::Ref<const Eigen::VectorXd>& qdd, const Eigen::Ref<const Eigen::VectorXd>& tau) {
  if (!has_reference_) {
    q_des = q;
    qd_des = qd;
  }
  qdd_des = qdd;
  tau_ff = tau;
  has_reference_ = true;
}

Eigen::VectorXd JointServoCore::step(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qd,
                                     const Eigen::Ref<const Eigen::VectorXd>& tau_measured, double dt_s,
                                     double velocity_leak, double position_leak) {
  if (!has_reference_) throw std::invalid_argument("JointServo called before set_reference");
  const ServoGains& k = gains_;
  leaky_integrate(qd_des, qdd_des, qd, velocity_leak, dt_s);
  leaky_integrate(q_des, qd_des, q, position_leak, dt_s);
  Eigen::VectorXd torque(n_);
  for (Eigen::Index i = 0; i < n_; ++i) torque(i) = k.viscous_feed_forward ? tau_ff(i) + k.k_ff_qd(i) * qd(i) : tau_ff(i);
  if (k.hybrid) {
    for (Eigen::Index i = 0; i < n_; ++i) {
      const double vel_err = qd_des(i) - qd(i), pos_err = q_des(i) - q(i);
      double t = k.k_q_i(i) * pos_err;
      t *= dt_s;
      q_int(i) += t;
      q_int(i) = std::min(std::max(q_int(i), -k.integral_limit_nm), k.integral_limit_nm);
      t = k.k_q_p(i) * pos_err;
      t += k.k_vel_err(i) * vel_err;
      t += q_int(i);
      torque(i) = torque(i) + t;
    }
  }
  for (Eigen::Index i = 0; i < n_; ++i) {
    double tau_err = torque(i) - tau_measured(i);
    if (k.torque_integral) {
      double t2 = k.k_tau_i(i) * tau_err;
      t2 *= dt_s;
      tau_int(i) += t2;
      tau_int(i) = std::min(std::max(tau_int(i), -k.integral_limit_nm), k.integral_limit_nm);
    }
    tau_err *= k.k_tau_p(i);
    torque(i) = torque(i) + tau_err;
    if (k.torque_integral) torque(i) += tau_int(i);
  }
  return torque;
}

}  // namespace atlas_core
