// The simulation's compiled module (atlas_env.envs._sim): the env's per-tick work between QP ticks.
#include "physics_loop_bindings.hpp"

#include <mujoco/mujoco.h>

#include <string>

namespace nb = nanobind;

NB_MODULE(_sim, m) {
  // The module reads MjModel/MjData through the headers it was built with: another MuJoCo at run time
  // would lay them out differently.
  if (mj_version() != mjVERSION_HEADER) {
    throw nb::import_error(("atlas_env.envs._sim was built against MuJoCo " + std::to_string(mjVERSION_HEADER) +
                            " but loads " + std::to_string(mj_version()) + ": reinstall the package").c_str());
  }
  bind_physics_loop(m);
}
