// One tick of the robot's sensors as the simulation's C++ side shares them: atlas_env.controller.interfaces
// .SensorReadings' fields, float64, fixed sizes.
#pragma once

#include <array>

namespace atlas_sim {

inline constexpr int NUM_JOINTS = 30;  // atlas_env.robot.NUM_JOINTS (the Python facade checks they agree)

struct Readings {  // one tick of the robot's sensors, float64, SensorReadings' fields
  double time_s = 0.0;
  std::array<double, NUM_JOINTS> joint_position{}, joint_velocity{}, joint_torque{};
  std::array<double, 4> imu_orientation_wxyz{};
  std::array<double, 3> imu_angular_velocity{}, imu_linear_acceleration{};
  std::array<double, 6> foot_force{}, foot_torque{};  // (2, 3) row-major: left then right
};

}  // namespace atlas_sim
