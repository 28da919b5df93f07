// AtlasController.tick between QP ticks (atlas_env/controller/controller.py) in one call: the readings'
// check, the sensor processing, the estimator's advance, the joint servo, the hold of the last command on a
// non-finite one and the effort limits, over the compiled stages the Python controller owns. A physics loop
// in another compiled module reaches it through controller_tick_api.hpp's C ABI.
#pragma once

#include "../common/controller_tick_api.hpp"
#include "estimator.hpp"
#include "sensor_processing.hpp"
#include "servo.hpp"

#include <Eigen/Core>

#include <stdexcept>

namespace atlas_core {

// message (message_size chars with the terminating NUL) from what, cut to fit; nothing when message is null.
void copy_message(const char* what, char* message, int message_size);

// call() (a controller_tick_api.hpp return code) at the C ABI: no exception crosses it. std::invalid_argument
// (bad readings) is kBadReadings, another exception kFailed, with its message copied.
template <typename Call>
int call_with_codes(Call&& call, char* message, int message_size) {
  try {
    return call();
  } catch (const std::invalid_argument& e) {
    copy_message(e.what(), message, message_size);
    return atlas_tick::kBadReadings;
  } catch (const std::exception& e) {
    copy_message(e.what(), message, message_size);
    return atlas_tick::kFailed;
  }
}

struct ControllerTickSettings {
  double dt_s = 0.001;
  double velocity_leak = 1.0, position_leak = 1.0;  // the servo's per-tick leak factors at dt_s
  Eigen::VectorXd lower_effort, upper_effort;       // (joints,)
};

class ControllerTick {
 public:
  // processor: null when the controller's sensor processing is off (it passes the readings through).
  ControllerTick(SensorProcessorCore* processor, StateEstimatorCore& estimator, JointServoCore& servo,
                 const ControllerTickSettings& settings);
  // The command the hold falls back to (the Python controller's last torque) before a run of ticks.
  void set_last_torque(const Eigen::Ref<const Eigen::VectorXd>& torque);
  const Eigen::VectorXd& last_torque() const { return last_torque_; }
  // One tick on readings laid out as atlas_tick's (kReadingsSize); throws std::invalid_argument naming a
  // non-finite reading or a bad quaternion, std::logic_error before the servo's first reference.
  void tick(const double* readings, double* torque);
  // A QP tick's two halves around the QP, which re-references the servo in between: sense (the check, the
  // processing, the estimator's advance; the processed joints kept) and actuate (the servo on them, the hold,
  // the effort limits). tick is sense then actuate.
  void sense(const double* readings);
  void actuate(double* torque);
  // The last sensed joint positions and velocities after the processing (what the servo is referenced from).
  const Eigen::VectorXd& joint_position() const { return q_; }
  const Eigen::VectorXd& joint_velocity() const { return qd_; }
  atlas_tick::ControllerTickApi api();

 private:
  void check(const double* readings) const;
  void process_and_estimate(const double* readings);  // sense after its checks

  SensorProcessorCore* processor_;
  StateEstimatorCore& estimator_;
  JointServoCore& servo_;
  ControllerTickSettings s_;
  Eigen::VectorXd q_, qd_, tau_, gyro_, acc_, last_torque_;
  bool sensed_ = false;  // sense ran since the last actuate
};

}  // namespace atlas_core
