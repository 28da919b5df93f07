// Python bindings of SensorEffectsCore; every argument is checked here or in the core before any state
// changes (a wrong shape or a NaN: ValueError naming it; before reset or out of noise rows: RuntimeError).
#include "array_io.hpp"
#include "bindings.hpp"
#include "sensor_effects.hpp"

#include <nanobind/stl/string.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace atlas_sim::py {

namespace {

NoiseStream stream_of(const std::string& name) {
  for (int k = 0; k < NUM_NOISE_STREAMS; ++k) {
    if (name == noise_stream_name(static_cast<NoiseStream>(k))) return static_cast<NoiseStream>(k);
  }
  throw nb::value_error(("unknown noise stream " + name + "; streams are imu, encoders, joint_torque, force_torque").c_str());
}

// ``rows`` checked as (k, *shape) of one tick's row of the stream (NoiseBlock's shape).
InArray checked_rows(NoiseStream stream, nb::handle rows) {
  switch (stream) {
    case NoiseStream::imu: return checked(rows, "rows", {-1, 3, 3});
    case NoiseStream::encoders: return checked(rows, "rows", {-1, 2, NUM_JOINTS});
    case NoiseStream::joint_torque: return checked(rows, "rows", {-1, NUM_JOINTS});
    case NoiseStream::force_torque: return checked(rows, "rows", {-1, 2, 2, 3});
  }
  throw nb::value_error("unknown noise stream");
}

double non_negative(nb::handle obj, const char* name) {
  const double x = finite_number(obj, name);
  if (!(x >= 0.0)) throw nb::value_error((std::string(name) + " must be finite and >= 0").c_str());
  return x;
}

bool flag(nb::handle obj, const char* name) {
  if (!nb::isinstance<nb::bool_>(obj)) throw nb::value_error((std::string(name) + " must be True or False").c_str());
  return nb::cast<bool>(obj);
}

using FlatOut = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

bool changes_orientation(const SensorEffectsSettings& s) { return s.imu && (s.attitude_filter || s.orientation_yaw_drift); }

// The readings from their arrays: shapes checked here, finiteness in the core (SensorReadings.validate's message).
Readings read_readings(double time_s, nb::handle joint_position, nb::handle joint_velocity, nb::handle joint_torque,
                       nb::handle imu_orientation_wxyz, nb::handle imu_angular_velocity,
                       nb::handle imu_linear_acceleration, nb::handle foot_force, nb::handle foot_torque) {
  Readings r;
  r.time_s = time_s;
  read_into(joint_position, "joint_position", {NUM_JOINTS}, r.joint_position.data(), false);
  read_into(joint_velocity, "joint_velocity", {NUM_JOINTS}, r.joint_velocity.data(), false);
  read_into(joint_torque, "joint_torque", {NUM_JOINTS}, r.joint_torque.data(), false);
  read_into(imu_orientation_wxyz, "imu_orientation_wxyz", {4}, r.imu_orientation_wxyz.data(), false);
  read_into(imu_angular_velocity, "imu_angular_velocity", {3}, r.imu_angular_velocity.data(), false);
  read_into(imu_linear_acceleration, "imu_linear_acceleration", {3}, r.imu_linear_acceleration.data(), false);
  read_into(foot_force, "foot_force", {2, 3}, r.foot_force.data(), false);
  read_into(foot_torque, "foot_torque", {2, 3}, r.foot_torque.data(), false);
  return r;
}

// The changed fields of r, flat in changed_fields' order, into dst (nullptr: only count); the doubles written.
std::size_t write_changed(const SensorEffectsSettings& s, const Readings& r, double* dst) {
  std::size_t n = 0;
  auto put = [&](const auto& field) {
    if (dst != nullptr) std::copy(field.begin(), field.end(), dst + n);
    n += field.size();
  };
  if (s.encoders) {
    put(r.joint_position);
    put(r.joint_velocity);
  }
  if (s.joint_torque) put(r.joint_torque);
  if (changes_orientation(s)) put(r.imu_orientation_wxyz);
  if (s.imu) {
    put(r.imu_angular_velocity);
    put(r.imu_linear_acceleration);
  }
  if (s.force_torque) {
    put(r.foot_force);
    put(r.foot_torque);
  }
  return n;
}

// The fields apply changes, in SensorReadings._FIELDS order.
nb::tuple changed_fields(const SensorEffectsSettings& s) {
  nb::list names;
  if (s.encoders) {
    names.append("joint_position");
    names.append("joint_velocity");
  }
  if (s.joint_torque) names.append("joint_torque");
  if (changes_orientation(s)) names.append("imu_orientation_wxyz");
  if (s.imu) {
    names.append("imu_angular_velocity");
    names.append("imu_linear_acceleration");
  }
  if (s.force_torque) {
    names.append("foot_force");
    names.append("foot_torque");
  }
  return nb::tuple(names);
}

// A new NumPy array holding a copy (a Python object: a property's default policy would refer to the core).
nb::object owned(const double* data, std::initializer_list<std::size_t> shape) {
  return nb::cast(new_array(data, shape), nb::rv_policy::move);
}

template <std::size_t N>
nb::object copy_of(const std::array<double, N>& a, std::initializer_list<std::size_t> shape) {
  return owned(a.data(), shape);
}

}  // namespace

void bind_sensor_effects(nb::module_& m) {
  nb::dict streams;
  streams["imu"] = nb::make_tuple(3, 3);
  streams["encoders"] = nb::make_tuple(2, NUM_JOINTS);
  streams["joint_torque"] = nb::make_tuple(NUM_JOINTS);
  streams["force_torque"] = nb::make_tuple(2, 2, 3);
  m.attr("NOISE_STREAMS") = streams;  // the shape of one tick's row of each stream

  nb::class_<SensorEffectsCore>(m, "SensorEffectsCore")
      .def(
          "__init__",
          [](SensorEffectsCore* p, nb::handle imu, nb::handle gyro_bias_random_walk_rad_s_per_sqrt_s,
             nb::handle orientation_yaw_drift, nb::handle attitude_filter_time_constant_s,
             nb::handle attitude_filter_gate_m_s2, nb::handle gravity_m_s2, nb::handle encoders,
             nb::handle stiffness_nm_per_rad, nb::handle backlash_rad, nb::handle quantization_rad,
             nb::handle joint_torque, nb::handle force_torque) {
            SensorEffectsSettings s;
            s.imu = flag(imu, "imu");
            s.gyro_bias_random_walk_rad_s_per_sqrt_s =
                non_negative(gyro_bias_random_walk_rad_s_per_sqrt_s, "gyro_bias_random_walk_rad_s_per_sqrt_s");
            s.orientation_yaw_drift = flag(orientation_yaw_drift, "orientation_yaw_drift");
            s.attitude_filter = !attitude_filter_time_constant_s.is_none();
            if (s.attitude_filter) {
              s.attitude_filter_time_constant_s =
                  finite_number(attitude_filter_time_constant_s, "attitude_filter_time_constant_s");
            }
            s.attitude_filter_gate_m_s2 = non_negative(attitude_filter_gate_m_s2, "attitude_filter_gate_m_s2");
            s.gravity_m_s2 = finite_number(gravity_m_s2, "gravity_m_s2");
            s.encoders = flag(encoders, "encoders");
            s.elasticity = !stiffness_nm_per_rad.is_none();
            if (s.elasticity) read_into(stiffness_nm_per_rad, "stiffness_nm_per_rad", {NUM_JOINTS}, s.nominal_stiffness_nm_per_rad.data());
            s.backlash_rad = non_negative(backlash_rad, "backlash_rad");
            s.quantization_rad = non_negative(quantization_rad, "quantization_rad");
            s.joint_torque = flag(joint_torque, "joint_torque");
            s.force_torque = flag(force_torque, "force_torque");
            new (p) SensorEffectsCore(s);  // validate(s): std::invalid_argument is a ValueError
          },
          nb::kw_only(), "imu"_a.none() = false, "gyro_bias_random_walk_rad_s_per_sqrt_s"_a.none() = 0.0,
          "orientation_yaw_drift"_a.none() = false, "attitude_filter_time_constant_s"_a.none() = nb::none(),
          "attitude_filter_gate_m_s2"_a.none() = 0.0, "gravity_m_s2"_a.none() = 9.81, "encoders"_a.none() = false,
          "stiffness_nm_per_rad"_a.none() = nb::none(), "backlash_rad"_a.none() = 0.0, "quantization_rad"_a.none() = 0.0,
          "joint_torque"_a.none() = false, "force_torque"_a.none() = false,
          "SensorEffects' tick for these effects (each off unless True; stiffness_nm_per_rad None: no elasticity; "
          "attitude_filter_time_constant_s None: the older yaw-drift model).")
      .def_prop_ro("active", &SensorEffectsCore::active)
      .def_prop_ro("is_reset", &SensorEffectsCore::is_reset)
      .def_prop_ro("changed_fields", [](const SensorEffectsCore& c) { return changed_fields(c.settings()); },
                   "the SensorReadings fields apply returns, in its order")
      .def(
          "reset",
          [](SensorEffectsCore& c, nb::handle gyro_bias, nb::handle accelerometer_bias, nb::handle stiffness,
             nb::handle joint_torque_bias, nb::handle ft_offset) {
            std::array<double, 3> gb, ab;
            std::array<double, NUM_JOINTS> tb;
            std::array<double, 12> ft;
            read_into(gyro_bias, "gyro_bias", {3}, gb.data());
            read_into(accelerometer_bias, "accelerometer_bias", {3}, ab.data());
            std::optional<std::array<double, NUM_JOINTS>> k;
            if (!stiffness.is_none()) {
              InArray a = checked(stiffness, "stiffness", {-1});
              if (a.shape(0) != 0) {
                if (a.shape(0) != NUM_JOINTS) throw nb::value_error("stiffness must have shape (30,) or be empty");
                k.emplace();
                copy_to(a, k->data());
              }
            }
            read_into(joint_torque_bias, "joint_torque_bias", {NUM_JOINTS}, tb.data());
            read_into(ft_offset, "ft_offset", {2, 2, 3}, ft.data());
            c.reset(gb, ab, k, tb, ft);
          },
          "gyro_bias"_a.none(), "accelerometer_bias"_a.none(), "stiffness"_a.none(), "joint_torque_bias"_a.none(), "ft_offset"_a.none(),
          "A new episode with its draws (zeros for an effect off; stiffness None or empty: the nominal); "
          "drops every noise row left.")
      .def("stream_active", [](const SensorEffectsCore& c, const std::string& s) { return c.stream_active(stream_of(s)); })
      .def("rows_available", [](const SensorEffectsCore& c, const std::string& s) { return c.rows_available(stream_of(s)); })
      .def("ticks_available", [](const SensorEffectsCore& c) -> nb::object {
            const std::size_t n = c.ticks_available();
            return n == std::numeric_limits<std::size_t>::max() ? nb::none() : nb::object(nb::int_(n));
          }, "the ticks apply can run on the rows held (None: no stream is active)")
      .def(
          "push_noise",
          [](SensorEffectsCore& c, const std::string& s, nb::handle rows) {
            const NoiseStream stream = stream_of(s);
            const InArray a = checked_rows(stream, rows);
            std::vector<double> values(a.size());
            copy_to(a, values.data());
            c.push_noise(stream, values.data(), a.shape(0));
          },
          "stream"_a, "rows"_a.none(), "Append rows (k, *NOISE_STREAMS[stream]): the stream's next k ticks of scaled draws.")
      .def_prop_ro("changed_size", [](const SensorEffectsCore& c) { return write_changed(c.settings(), Readings{}, nullptr); },
                   "the doubles apply_into writes: the changed fields, flat, in changed_fields' order")
      .def(
          "apply_into",
          [](SensorEffectsCore& c, nb::handle out, double time_s, double dt_s, nb::handle joint_position,
             nb::handle joint_velocity, nb::handle joint_torque, nb::handle imu_orientation_wxyz,
             nb::handle imu_angular_velocity, nb::handle imu_linear_acceleration, nb::handle foot_force,
             nb::handle foot_torque) {
            const std::size_t n = write_changed(c.settings(), Readings{}, nullptr);
            FlatOut o;
            if (!nb::try_cast(out, o, false) || o.shape(0) != n) {
              throw nb::value_error(("out must be a writable C-contiguous float64 array of shape (" + std::to_string(n) + ",)").c_str());
            }
            Readings r = read_readings(time_s, joint_position, joint_velocity, joint_torque, imu_orientation_wxyz,
                                       imu_angular_velocity, imu_linear_acceleration, foot_force, foot_torque);
            c.apply(r, dt_s, r);
            write_changed(c.settings(), r, o.data());
          },
          "out"_a.none(), "time_s"_a, "dt_s"_a, "joint_position"_a.none(), "joint_velocity"_a.none(), "joint_torque"_a.none(),
          "imu_orientation_wxyz"_a.none(), "imu_angular_velocity"_a.none(), "imu_linear_acceleration"_a.none(),
          "foot_force"_a.none(), "foot_torque"_a.none(),
          "One tick: the changed fields written flat into out (changed_size,), in changed_fields' order (the "
          "facade's fast path: one array a tick, the fields its views); one noise row of each active stream used.")
      .def(
          "apply",
          [](SensorEffectsCore& c, double time_s, double dt_s, nb::handle joint_position, nb::handle joint_velocity,
             nb::handle joint_torque, nb::handle imu_orientation_wxyz, nb::handle imu_angular_velocity,
             nb::handle imu_linear_acceleration, nb::handle foot_force, nb::handle foot_torque) {
            Readings r = read_readings(time_s, joint_position, joint_velocity, joint_torque, imu_orientation_wxyz,
                                       imu_angular_velocity, imu_linear_acceleration, foot_force, foot_torque);
            c.apply(r, dt_s, r);
            const SensorEffectsSettings& s = c.settings();
            nb::list out;  // changed_fields' order
            if (s.encoders) {
              out.append(copy_of(r.joint_position, {NUM_JOINTS}));
              out.append(copy_of(r.joint_velocity, {NUM_JOINTS}));
            }
            if (s.joint_torque) out.append(copy_of(r.joint_torque, {NUM_JOINTS}));
            if (changes_orientation(s)) out.append(copy_of(r.imu_orientation_wxyz, {4}));
            if (s.imu) {
              out.append(copy_of(r.imu_angular_velocity, {3}));
              out.append(copy_of(r.imu_linear_acceleration, {3}));
            }
            if (s.force_torque) {
              out.append(copy_of(r.foot_force, {2, 3}));
              out.append(copy_of(r.foot_torque, {2, 3}));
            }
            return nb::tuple(out);
          },
          "time_s"_a, "dt_s"_a, "joint_position"_a.none(), "joint_velocity"_a.none(), "joint_torque"_a.none(), "imu_orientation_wxyz"_a.none(),
          "imu_angular_velocity"_a.none(), "imu_linear_acceleration"_a.none(), "foot_force"_a.none(), "foot_torque"_a.none(),
          "One tick: the changed fields (changed_fields' names), new arrays; one noise row of each active stream used.")
      .def_prop_ro("gyro_bias_rad_s", [](const SensorEffectsCore& c) { return copy_of(c.gyro_bias_rad_s(), {3}); })
      .def_prop_ro("yaw_drift_rad", &SensorEffectsCore::yaw_drift_rad)
      .def_prop_ro("attitude_wxyz", [](const SensorEffectsCore& c) -> nb::object {
        return c.has_attitude() ? copy_of(c.attitude_wxyz(), {4}) : nb::none();
      }, "the IMU filter's orientation (None until its first tick, and without the filter)")
      .def_prop_ro("accelerometer_bias_m_s2", [](const SensorEffectsCore& c) { return copy_of(c.accelerometer_bias_m_s2(), {3}); })
      .def_prop_ro("joint_torque_bias_nm", [](const SensorEffectsCore& c) { return copy_of(c.joint_torque_bias_nm(), {NUM_JOINTS}); })
      .def_prop_ro("foot_force_offset_n", [](const SensorEffectsCore& c) { return owned(c.ft_offset().data(), {2, 3}); })
      .def_prop_ro("foot_torque_offset_nm", [](const SensorEffectsCore& c) { return owned(c.ft_offset().data() + 6, {2, 3}); })
      .def_prop_ro("true_stiffness_nm_per_rad", [](const SensorEffectsCore& c) -> nb::object {
        return c.settings().encoders && c.settings().elasticity ? copy_of(c.true_stiffness_nm_per_rad(), {NUM_JOINTS})
                                                                : nb::none();
      });
}

}  // namespace atlas_sim::py
