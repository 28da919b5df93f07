// What each part of the simulation module (atlas_env.envs._sim) adds to it: bindings.cpp calls them all.
#pragma once

#include <nanobind/nanobind.h>

namespace atlas_sim::py {

void bind_sensor_effects(nanobind::module_& m);  // SensorEffectsCore (sensor_effects_bindings.cpp)
void bind_actuator(nanobind::module_& m);  // ActuatorCore (actuator_bindings.cpp)

}  // namespace atlas_sim::py
