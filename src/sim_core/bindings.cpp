// The simulation's compiled module (atlas_env.envs._sim): the per-tick sensor effects and actuator model
// of atlas_env.envs.effects, bit for bit. Each part binds itself; a part is added by one call here.
#include "bindings.hpp"
#include "readings.hpp"

namespace nb = nanobind;

NB_MODULE(_sim, m) {
  m.doc() = "The simulation's compiled per-tick effects: sensor effects and actuator model (atlas_env.envs.effects).";
  m.attr("NUM_JOINTS") = atlas_sim::NUM_JOINTS;
  atlas_sim::py::bind_sensor_effects(m);
  atlas_sim::py::bind_actuator(m);
}
