// The env's physics ticks between two QP ticks in one call: for each tick, the robot's ideal sensor readings
// from MjData (AtlasSimulation.ideal_readings), the sensor effects, the controller's compiled tick (through
// controller_tick_api.hpp's C ABI), the actuator model, the pushes, and mj_step: AtlasSimulation.readings,
// AtlasController.tick and AtlasSimulation.step, operation for operation, without Python between them.
#pragma once

#include "../common/controller_tick_api.hpp"

#include <mujoco/mujoco.h>

#include <array>
#include <string>
#include <vector>

namespace atlas_sim {

struct Push {  // simulation.Push: force_n on body from start_s for duration_s
  int body;
  double start_s, duration_s;
  std::array<double, 3> force_n;
};

// Where ideal_readings gathers from: encoders then the pelvis quaternion (qpos), encoder rates then the
// pelvis rate (qvel), the accelerometer then the ankle force-torque sensors l force, l torque, r force,
// r torque (sensordata).
struct Gathers {
  std::array<int, atlas_tick::kJoints + 4> qpos;
  std::array<int, atlas_tick::kJoints + 3> qvel;
  std::array<int, 15> sensor;
};

// Why run_ticks stopped before its ticks were all run (after a QP tick of the controller's qp_tick).
enum class Stop {
  kNone,      // all ticks run
  kNotArmed,  // at a QP tick the controller's compiled QP tick was not armed: the readings sensed, no more
  kEvent,     // at a QP tick an event: the readings sensed and the controller's estimator advanced
  kToRecord,  // at a QP tick the solve failed: all done but the servo's torque and the step
  kFell,      // after a QP tick's step the fall rule held (that tick counted)
  kBadReadings,  // the controller refused a tick's readings (error_message): the readings sensed, no more
  kFailed,       // the controller's tick failed otherwise (error_message): the readings sensed, no more
};

// AtlasSimulation.has_fallen: the root body's subtree CoM below min_com_height_m, or a geom other than the
// soles touching the ground (by geom id).
struct FallRule {
  int root_body = 0;
  double min_com_height_m = 0.0;
  std::vector<char> is_ground, is_sole;
};

bool has_fallen(const mjData* d, const FallRule& rule);

// The QP ticks of a run: every period-th tick from first, by the controller's compiled QP tick.
struct QpTicks {
  const atlas_tick::ControllerQpTickApi* controller = nullptr;
  int period = 1, first = 0;
  atlas_tick::QpTickLog* log = nullptr;  // a row per QP tick run (room for all of the run's QP ticks)
  const FallRule* fall = nullptr;        // null: no fall check
};

struct LoopResult {
  int ticks = 0;                        // ticks run
  double last_readings_time_s = 0.0;    // the time of the last readings the controller got
  double last_tick_time_s = 0.0;        // the time of the readings of the last tick run to its end
  bool pushing = false;                 // some force is in xfrc_applied
  std::array<double, atlas_tick::kJoints> last_torque{};  // the controller's last command
  double mujoco_s = 0.0;                // wall seconds spent in mj_step (the benchmarks' bare MuJoCo, same run)
  int qp_ticks = 0;                     // QP ticks run (rows of the log)
  bool last_qp = false;                 // the last tick run was a QP tick
  Stop stop = Stop::kNone;
  // At a stop before a tick's end (all but kNone and kFell): that tick's readings
  std::array<double, atlas_tick::kReadingsSize> stop_readings{};
  std::string error_message;  // kBadReadings, kFailed
};

// The per-tick hooks of the env's effects; null: the effect is off (readings and commands pass through).
struct Effects {
  // readings (kReadingsSize, ideal in, sensed out), dt since the previous readings (0 for the first)
  void (*sense)(void* self, double* readings, double dt_s) = nullptr;
  void* sense_self = nullptr;
  // torque command in, applied torque out (kJoints), the physics dt
  void (*actuate)(void* self, double* torque, double dt_s) = nullptr;
  void* actuate_self = nullptr;
};

void ideal_readings(const mjData* d, const Gathers& g, double* readings);

// AtlasSimulation.readings: the ideal readings, then the sensor effects (dt since previous_time_s, 0 when it
// is NaN: the first readings).
void sense(const mjData* d, const Gathers& g, double previous_time_s, const Effects& effects, double* readings);

// AtlasSimulation.step: the torque command (kJoints, changed in place) through the actuator model into
// ctrl, the pushes (pushing: some force is in xfrc_applied; returned for after the step), mj_step (its wall
// seconds added to mujoco_s).
bool step(const mjModel* m, mjData* d, double* torque, bool pushing, const std::vector<Push>& pushes,
          const Effects& effects, double& mujoco_s);

// Runs ticks (>= 0) ticks. previous_time_s: the time of the readings before these (NaN: none yet).
// The controller's failed tick stops the run there (kBadReadings, kFailed, with its message), the ticks
// before it counted, for the caller to raise as the Python controller would in that tick.
// With qp.controller: also the QP ticks (the log and the fall rule after each), stopping at one that needs
// Python (LoopResult.stop). Without: no tick may be a QP tick.
LoopResult run_ticks(const mjModel* m, mjData* d, const Gathers& g, int ticks, double previous_time_s, bool pushing,
                     const std::vector<Push>& pushes, const atlas_tick::ControllerTickApi& controller,
                     const Effects& effects, const QpTicks& qp = QpTicks());

}  // namespace atlas_sim
