// controller_tick.hpp: AtlasController.tick's path between QP ticks, stage for stage as the Python controller
// runs it over the same compiled stages, so the same torques bit for bit (tests/test_physics_loop.py).
#include "controller_tick.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

namespace atlas_core {

namespace {

using namespace atlas_tick;

struct Field {
  const char* name;
  int offset, size;
};

// SensorReadings._FIELDS, the names its validate() reports
constexpr Field kFields[] = {
    {"joint_position", kJointPosition, kJoints},        {"joint_velocity", kJointVelocity, kJoints},
    {"joint_torque", kJointTorque, kJoints},            {"imu_orientation_wxyz", kImuOrientationWxyz, 4},
    {"imu_angular_velocity", kImuAngularVelocity, 3},   {"imu_linear_acceleration", kImuLinearAcceleration, 3},
    {"foot_force", kFootForce, 6},                      {"foot_torque", kFootTorque, 6},
};

Eigen::Map<const Eigen::VectorXd> segment(const double* r, int offset, int size) {
  return Eigen::Map<const Eigen::VectorXd>(r + offset, size);
}

int call_tick(void* self, const double* readings, double* torque, char* message, int message_size) {
  return call_with_codes(
      [&] {
        static_cast<ControllerTick*>(self)->tick(readings, torque);
        return atlas_tick::kTicked;
      },
      message, message_size);
}

}  // namespace

void copy_message(const char* what, char* message, int message_size) {
  if (message == nullptr || message_size <= 0) return;
  std::strncpy(message, what, static_cast<std::size_t>(message_size) - 1);
  message[message_size - 1] = '\0';
}

ControllerTick::ControllerTick(SensorProcessorCore* processor, StateEstimatorCore& estimator, JointServoCore& servo,
                               const ControllerTickSettings& settings)
    : processor_(processor), estimator_(estimator), servo_(servo), s_(settings) {
  if (servo.joints() != kJoints || estimator.nq() - 7 != kJoints || (processor != nullptr && processor->joints() != kJoints)) {
    throw std::invalid_argument("the controller tick's stages must have 30 joints");
  }
  if (s_.lower_effort.size() != kJoints || s_.upper_effort.size() != kJoints) {
    throw std::invalid_argument("the effort limits must have one value per joint");
  }
  if (!(std::isfinite(s_.dt_s) && s_.dt_s > 0.0)) throw std::invalid_argument("dt_s must be finite and > 0");
  q_.resize(kJoints);
  qd_.resize(kJoints);
  tau_.resize(kJoints);
  gyro_.resize(3);
  acc_.resize(3);
  last_torque_ = Eigen::VectorXd::Zero(kJoints);
}

void ControllerTick::set_last_torque(const Eigen::Ref<const Eigen::VectorXd>& torque) {
  if (torque.size() != kJoints || !torque.allFinite()) throw std::invalid_argument("the last torque must be 30 finite numbers");
  last_torque_ = torque;
}

void ControllerTick::check(const double* r) const {
  if (!std::isfinite(r[kTime])) throw std::invalid_argument("sensor reading time_s is not finite");
  for (const Field& f : kFields) {
    for (int i = 0; i < f.size; ++i) {
      if (!std::isfinite(r[f.offset + i])) throw std::invalid_argument(std::string("sensor reading ") + f.name + " is not finite");
    }
  }
  if (!is_unit_quaternion(r + kImuOrientationWxyz)) {
    throw std::invalid_argument("imu_orientation_wxyz must be a unit quaternion");
  }
}

void ControllerTick::tick(const double* r, double* torque) {
  check(r);
  if (!estimator_.is_reset()) throw std::logic_error("StateEstimator.update before reset");
  if (!servo_.has_reference()) throw std::logic_error("JointServo called before set_reference");
  process_and_estimate(r);
  actuate(torque);
}

void ControllerTick::sense(const double* r) {
  check(r);
  if (!estimator_.is_reset()) throw std::logic_error("StateEstimator.update before reset");
  process_and_estimate(r);
}

void ControllerTick::process_and_estimate(const double* r) {
  q_ = segment(r, kJointPosition, kJoints);
  qd_ = segment(r, kJointVelocity, kJoints);
  tau_ = segment(r, kJointTorque, kJoints);
  gyro_ = segment(r, kImuAngularVelocity, 3);
  acc_ = segment(r, kImuLinearAcceleration, 3);
  if (processor_ != nullptr) processor_->process(r[kTime], s_.dt_s, q_, qd_, tau_, gyro_, acc_);
  EstimatorReadings e;
  e.time_s = r[kTime];
  e.imu_orientation_wxyz = r + kImuOrientationWxyz;
  e.imu_angular_velocity = gyro_.data();
  e.imu_linear_acceleration = acc_.data();
  e.joint_position = q_.data();
  e.joint_velocity = qd_.data();
  e.foot_force_z[0] = r[kFootForce + 2];
  e.foot_force_z[1] = r[kFootForce + 5];
  estimator_.advance(e);
  sensed_ = true;
}

void ControllerTick::actuate(double* torque) {
  if (!sensed_) throw std::logic_error("ControllerTickCore.actuate without sense");
  if (!servo_.has_reference()) throw std::logic_error("JointServo called before set_reference");
  sensed_ = false;
  Eigen::VectorXd command = servo_.step(q_, qd_, tau_, s_.dt_s, s_.velocity_leak, s_.position_leak);
  // Never send NaN: hold the last good command (the Python controller tests the sum; a finite sum of these
  // finite-or-not elements is the same test short of an overflow no servo torque reaches).
  if (!command.allFinite()) command = last_torque_;
  for (int i = 0; i < kJoints; ++i) {
    const double lo = std::max(command(i), s_.lower_effort(i));  // np.maximum then np.minimum, as the controller
    torque[i] = std::min(lo, s_.upper_effort(i));
  }
  last_torque_ = Eigen::Map<const Eigen::VectorXd>(torque, kJoints);
}

atlas_tick::ControllerTickApi ControllerTick::api() {
  return atlas_tick::ControllerTickApi{atlas_tick::kApiVersion, this, &call_tick};
}

}  // namespace atlas_core
