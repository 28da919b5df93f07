// The C ABI between two compiled modules: the controller's (atlas_env.controller._core) offers its 1 kHz
// tick between QP ticks, and the simulation's (atlas_env.envs._sim) calls it from its physics loop. Plain C
// types only: the two modules share no C++ classes, and the controller's module knows nothing of MuJoCo.
#pragma once

namespace atlas_tick {

constexpr int kJoints = 30;

// One tick of the robot's sensors as one float64 array: SensorReadings' fields in order, (2, 3) arrays
// row-major (left foot then right).
constexpr int kTime = 0;
constexpr int kJointPosition = 1;
constexpr int kJointVelocity = kJointPosition + kJoints;
constexpr int kJointTorque = kJointVelocity + kJoints;
constexpr int kImuOrientationWxyz = kJointTorque + kJoints;
constexpr int kImuAngularVelocity = kImuOrientationWxyz + 4;
constexpr int kImuLinearAcceleration = kImuAngularVelocity + 3;
constexpr int kFootForce = kImuLinearAcceleration + 3;
constexpr int kFootTorque = kFootForce + 6;
constexpr int kReadingsSize = kFootTorque + 6;

constexpr int kApiVersion = 2;
constexpr const char* kCapsuleName = "atlas_env.controller_tick";
constexpr const char* kQpCapsuleName = "atlas_env.controller_qp_tick";

// tick's return codes
constexpr int kTicked = 0;
constexpr int kBadReadings = 1;  // a reading not finite, not a unit quaternion (Python: ValueError)
constexpr int kFailed = 2;       // before a reset or the servo's first reference (Python: RuntimeError)
// qp_tick's other return codes: the tick needs Python, which goes on from where the compiled tick stopped
constexpr int kNotArmed = 3;   // nothing done: Python runs the whole tick
constexpr int kEvent = 4;      // the readings sensed (and the estimator advanced); Python runs the QP tick itself
constexpr int kToRecord = 5;   // the QP tick done but for the servo's torque: its solve failed, Python records it

struct ControllerTickApi {
  int version;  // kApiVersion
  void* self;
  // One controller tick that is not a QP tick: kTicked with the torque command in torque (kJoints), or
  // another code with a message and torque untouched.
  int (*tick)(void* self, const double* readings, double* torque, char* message, int message_size);
};

// A QP tick's figures read after it: its time, the controller's estimated ICP and its desired ICP (x, y).
struct QpTickLog {
  double time_s;
  double icp[2];
  double icp_des[2];
};

struct ControllerQpTickApi {
  int version;  // kApiVersion
  void* self;
  // One QP tick as the controller's compiled walking tick runs it: kTicked with the torque command in torque
  // (kJoints) and its figures in log; kNotArmed, kEvent or kToRecord (see above); or an error code with a
  // message.
  int (*qp_tick)(void* self, const double* readings, double* torque, QpTickLog* log, char* message,
                 int message_size);
};

}  // namespace atlas_tick
