// The 1 kHz state estimator of atlas_env.controller.estimation.StateEstimator (reset, advance, state),
// operation for operation on the same float arithmetic and the same kinematics, so that both agree to
// rounding. Python keeps the configuration (EstimatorConfig and the filter weights it derives) and the
// readings' validation; the model is the core's MJCF model with a scratch data of its own.
#pragma once

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include <Eigen/Core>

#include <array>
#include <string>

namespace atlas_core {

// The fields of EstimatorConfig the tick uses, and the weights Python derives from it (low_pass_alpha).
struct EstimatorSettings {
  double velocity_alpha = 1.0, position_alpha = 1.0, bias_alpha = 1.0;
  double trust_load_fraction = 0.3, trust_delay_s = 0.02;
  bool yaw_drift_compensation = true;
  double yaw_correction_rate_per_s = 2.0;
  bool tilt_correction = true;
  double tilt_correction_rate_per_s = 0.5, tilt_flat_foot_angular_velocity_radps = 0.2;
  bool bias_learning = true;
  double still_joint_velocity_radps = 0.05, still_angular_velocity_radps = 0.02;
  double accelerometer_bias_gain_per_s2 = 0.5;
  bool slip_detection = true;
  double slip_velocity_mps = 0.15;
};

// The estimator's input check on the IMU orientation (w, x, y, z): near unit length (the filter
// normalises it; far from 1 it is not an orientation).
inline bool is_unit_quaternion(const double* q) {
  const double norm2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
  return norm2 > 0.25 && norm2 < 4.0;
}

// One tick's readings, checked for shape and finiteness by the bindings.
struct EstimatorReadings {
  double time_s = 0.0;
  const double* imu_orientation_wxyz = nullptr;  // (4,)
  const double* imu_angular_velocity = nullptr;  // (3,)
  const double* imu_linear_acceleration = nullptr;  // (3,)
  const double* joint_position = nullptr;  // (nq - 7,)
  const double* joint_velocity = nullptr;  // (nv - 6,)
  double foot_force_z[2] = {0.0, 0.0};  // the ankle sensors' normal forces (left, right)
};

using Vec3d = std::array<double, 3>;
using Mat3d = std::array<Vec3d, 3>;  // rows

class StateEstimatorCore {
 public:
  StateEstimatorCore(const std::string& mjcf_path, const std::array<std::string, 2>& sole_frames, double dt_s,
                     double gravity_mps2, double total_mass_kg, const EstimatorSettings& settings);
  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  bool is_reset() const { return is_reset_; }

  void reset(const EstimatorReadings& r, double base_x, double base_y);
  void advance(const EstimatorReadings& r);
  // The estimate: q (nq,) with the base position, v (nv,) with the body-frame base velocity.
  Eigen::VectorXd q() const;
  Eigen::VectorXd v() const;

  std::array<bool, 2> trusted{{true, true}}, slipping{{false, false}};
  std::array<double, 2> load{{0.0, 0.0}};
  double yaw_correction_rad = 0.0;
  std::array<double, 2> tilt_correction_rad{{0.0, 0.0}};
  Vec3d gyro_bias{{0.0, 0.0, 0.0}}, accelerometer_bias{{0.0, 0.0, 0.0}};
  long slip_detections = 0;

 private:
  struct Feet {  // relative to the pelvis origin, world-aligned (estimation._feet_relative)
    std::array<Vec3d, 2> position, velocity, normal;
    std::array<double, 2> yaw, spin_radps;
  };
  Mat3d set_configuration(const EstimatorReadings& r);
  Feet feet_relative();
  void correct_tilt(const Feet& feet, const std::array<double, 2>& load);
  void detect_slip(const Vec3d& base_velocity, const Feet& feet, double time_s);
  bool is_still(const EstimatorReadings& r) const;

  pinocchio::Model model_;
  pinocchio::Data data_;
  std::array<pinocchio::FrameIndex, 2> sole_ids_{};
  double dt_, gravity_, weight_;
  EstimatorSettings s_;
  bool kinematics_every_tick_ = true;
  bool is_reset_ = false;
  Eigen::VectorXd q_, v_;  // scratch: the base at the origin, corrected orientation, joints
  Vec3d position_{{0.0, 0.0, 0.0}}, velocity_{{0.0, 0.0, 0.0}};
  std::array<Vec3d, 2> anchor_{};
  std::array<double, 2> anchor_yaw_{{0.0, 0.0}};
  Mat3d rotation_{}, previous_rotation_{};
  double last_time_ = 0.0;
  std::array<double, 2> loaded_since_{{0.0, 0.0}};
  std::array<bool, 2> loaded_{{false, false}};  // loaded_since_ is set (Python's "not None")
};

}  // namespace atlas_core
