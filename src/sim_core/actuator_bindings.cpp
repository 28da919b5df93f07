// Python bindings of ActuatorCore; the arguments are checked here (ValueError naming them).
#include "actuator.hpp"
#include "array_io.hpp"
#include "bindings.hpp"

#include <cmath>
#include <string>

namespace nb = nanobind;
using namespace nb::literals;

namespace atlas_sim::py {

void bind_actuator(nb::module_& m) {
  nb::class_<ActuatorCore>(m, "ActuatorCore")
      .def(
          "__init__",
          [](ActuatorCore* p, nb::handle delay_ticks, nb::handle bandwidth_hz) {
            long delay;
            if (nb::isinstance<nb::bool_>(delay_ticks) || !nb::try_cast(delay_ticks, delay, false) || delay < 0) {
              throw nb::value_error((std::string("delay_ticks must be an integer >= 0, got ") + nb::repr(delay_ticks).c_str()).c_str());
            }
            const bool lag = !bandwidth_hz.is_none();
            const double f = lag ? finite_number(bandwidth_hz, "bandwidth_hz") : 0.0;
            if (lag && !(f > 0.0)) {
              throw nb::value_error((std::string("bandwidth_hz must be > 0 or None, got ") + nb::repr(bandwidth_hz).c_str()).c_str());
            }
            new (p) ActuatorCore(static_cast<int>(delay), lag, f);
          },
          "delay_ticks"_a.none(), "bandwidth_hz"_a.none(),
          "ActuatorModel's delay line and first-order lag (bandwidth_hz None: no lag).")
      .def_prop_ro("delay_ticks", &ActuatorCore::delay_ticks)
      .def_prop_ro("bandwidth_hz", [](const ActuatorCore& a) -> nb::object {
        return a.lag() ? nb::object(nb::float_(a.bandwidth_hz())) : nb::none();
      })
      .def("reset", &ActuatorCore::reset)
      .def(
          "apply",
          [](ActuatorCore& a, nb::handle torque_cmd, double dt_s) {
            if (!(std::isfinite(dt_s) && dt_s >= 0.0)) throw nb::value_error("dt_s must be finite and >= 0");
            double u[NUM_JOINTS], out[NUM_JOINTS];
            read_into(torque_cmd, "torque_cmd", {NUM_JOINTS}, u);
            a.apply(u, dt_s, out);
            return new_array(out, {NUM_JOINTS});
          },
          "torque_cmd"_a.none(), "dt_s"_a, "One tick: the torque applied (a new array) for the command.")
      .def(
          "apply_into",
          [](ActuatorCore& a, nb::handle out, nb::handle torque_cmd, double dt_s) {
            nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> o;
            if (!nb::try_cast(out, o, false) || o.shape(0) != NUM_JOINTS) {
              throw nb::value_error("out must be a writable C-contiguous float64 array of shape (30,)");
            }
            if (!(std::isfinite(dt_s) && dt_s >= 0.0)) throw nb::value_error("dt_s must be finite and >= 0");
            double u[NUM_JOINTS];
            read_into(torque_cmd, "torque_cmd", {NUM_JOINTS}, u);
            a.apply(u, dt_s, o.data());
          },
          "out"_a.none(), "torque_cmd"_a.none(), "dt_s"_a,
          "One tick, the torque applied written into out (30,) (the facade's fast path: NumPy allocates it).");
}

}  // namespace atlas_sim::py
