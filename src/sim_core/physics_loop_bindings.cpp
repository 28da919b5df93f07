// Python bindings of the physics loop (atlas_env.envs._sim.PhysicsLoop). Every argument is checked here:
// a wrong shape, an index outside the model or a capsule of another kind is a ValueError naming it.
#include "physics_loop_bindings.hpp"

#include "actuator.hpp"
#include "physics_loop.hpp"
#include "sensor_effects.hpp"

#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using IntArray = nb::ndarray<const long, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Array = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

template <std::size_t N>
std::array<int, N> indices(nb::handle obj, const char* name, long bound) {
  IntArray a;
  if (!nb::try_cast(obj, a, false) || a.shape(0) != N) {
    throw nb::value_error((std::string(name) + " must be an int64 array of " + std::to_string(N) + " indices").c_str());
  }
  std::array<int, N> out{};
  for (std::size_t i = 0; i < N; ++i) {
    if (a.data()[i] < 0 || a.data()[i] >= bound) throw nb::value_error((std::string(name) + " has an index outside the model").c_str());
    out[i] = static_cast<int>(a.data()[i]);
  }
  return out;
}

static_assert(atlas_sim::NUM_JOINTS == atlas_tick::kJoints, "one joint count for the effects and the controller tick");

// The loop's per-tick hooks over this module's effects (the flat readings as the effects' Readings).
struct Hooks {
  atlas_sim::SensorEffectsCore* effects = nullptr;
  atlas_sim::ActuatorCore* actuator = nullptr;
  atlas_sim::Readings readings;
};

void copy_in(const double* flat, atlas_sim::Readings& r) {
  using namespace atlas_tick;
  r.time_s = flat[kTime];
  std::memcpy(r.joint_position.data(), flat + kJointPosition, sizeof(double) * kJoints);
  std::memcpy(r.joint_velocity.data(), flat + kJointVelocity, sizeof(double) * kJoints);
  std::memcpy(r.joint_torque.data(), flat + kJointTorque, sizeof(double) * kJoints);
  std::memcpy(r.imu_orientation_wxyz.data(), flat + kImuOrientationWxyz, sizeof(double) * 4);
  std::memcpy(r.imu_angular_velocity.data(), flat + kImuAngularVelocity, sizeof(double) * 3);
  std::memcpy(r.imu_linear_acceleration.data(), flat + kImuLinearAcceleration, sizeof(double) * 3);
  std::memcpy(r.foot_force.data(), flat + kFootForce, sizeof(double) * 6);
  std::memcpy(r.foot_torque.data(), flat + kFootTorque, sizeof(double) * 6);
}

void copy_out(const atlas_sim::Readings& r, double* flat) {
  using namespace atlas_tick;
  flat[kTime] = r.time_s;
  std::memcpy(flat + kJointPosition, r.joint_position.data(), sizeof(double) * kJoints);
  std::memcpy(flat + kJointVelocity, r.joint_velocity.data(), sizeof(double) * kJoints);
  std::memcpy(flat + kJointTorque, r.joint_torque.data(), sizeof(double) * kJoints);
  std::memcpy(flat + kImuOrientationWxyz, r.imu_orientation_wxyz.data(), sizeof(double) * 4);
  std::memcpy(flat + kImuAngularVelocity, r.imu_angular_velocity.data(), sizeof(double) * 3);
  std::memcpy(flat + kImuLinearAcceleration, r.imu_linear_acceleration.data(), sizeof(double) * 3);
  std::memcpy(flat + kFootForce, r.foot_force.data(), sizeof(double) * 6);
  std::memcpy(flat + kFootTorque, r.foot_torque.data(), sizeof(double) * 6);
}

void sense_hook(void* self, double* flat, double dt_s) {
  auto* h = static_cast<Hooks*>(self);
  copy_in(flat, h->readings);
  h->effects->apply(h->readings, dt_s, h->readings);
  copy_out(h->readings, flat);
}

void actuate_hook(void* self, double* torque, double dt_s) {
  static_cast<Hooks*>(self)->actuator->apply(torque, dt_s, torque);
}

// A MuJoCo struct's address, from the Python object (kept alive by the loop).
template <typename T>
T* address_of(nb::handle obj, const char* name) {
  if (!nb::hasattr(obj, "_address")) throw nb::value_error((std::string(name) + " must be a mujoco object").c_str());
  return reinterpret_cast<T*>(nb::cast<std::uintptr_t>(obj.attr("_address")));
}

class PhysicsLoop {
 public:
  PhysicsLoop(nb::object model, nb::object data, nb::handle qpos_gather, nb::handle qvel_gather, nb::handle sensor_gather)
      : model_obj_(std::move(model)), data_obj_(std::move(data)) {
    m_ = address_of<mjModel>(model_obj_, "model");
    d_ = address_of<mjData>(data_obj_, "data");
    if (m_->nu != atlas_tick::kJoints) throw nb::value_error("the model must have 30 actuators");
    g_.qpos = indices<atlas_tick::kJoints + 4>(qpos_gather, "qpos_gather", m_->nq);
    g_.qvel = indices<atlas_tick::kJoints + 3>(qvel_gather, "qvel_gather", m_->nv);
    g_.sensor = indices<15>(sensor_gather, "sensor_gather", m_->nsensordata);
  }

  nb::tuple run(int ticks, nb::handle previous_time_s, bool pushing, nb::handle pushes, nb::capsule controller,
                atlas_sim::SensorEffectsCore* sensor_effects, atlas_sim::ActuatorCore* actuator) {
    if (ticks < 0) throw nb::value_error("ticks must be >= 0");
    const auto* api = tick_api(controller);
    const double previous = time_or_nan(previous_time_s);
    const std::vector<atlas_sim::Push> p = checked_pushes(pushes);
    const atlas_sim::Effects effects = hooked(sensor_effects, actuator, ticks);
    atlas_sim::LoopResult r;
    {
      nb::gil_scoped_release release;  // (MjData is this env's own; nothing in the loop touches Python)
      r = atlas_sim::run_ticks(m_, d_, g_, ticks, previous, pushing, p, *api, effects);
    }
    mujoco_s_ += r.mujoco_s;
    return nb::make_tuple(r.ticks, r.last_readings_time_s, r.pushing, last_torque_array(r), stop_name(r.stop),
                          stop_readings(r), r.error_message, r.last_tick_time_s);
  }

  // run with the QP ticks too (the controller's compiled QP tick every qp_period ticks from qp_first), the
  // fall rule after each when check_fall: run's tuple with the QP ticks' logs (n, 5: time, icp, icp_des) and
  // whether the last tick was a QP tick after the last torque.
  nb::tuple run_qp(int ticks, nb::handle previous_time_s, bool pushing, nb::handle pushes, nb::capsule controller,
                   nb::capsule qp_controller, int qp_period, int qp_first, bool check_fall,
                   atlas_sim::SensorEffectsCore* sensor_effects, atlas_sim::ActuatorCore* actuator) {
    if (ticks < 0) throw nb::value_error("ticks must be >= 0");
    if (qp_period < 1 || qp_first < 0) throw nb::value_error("qp_period must be >= 1 and qp_first >= 0");
    if (check_fall && fall_.is_ground.empty()) throw nb::value_error("check_fall before set_fall_rule");
    const auto* api = tick_api(controller);
    if (std::strcmp(qp_controller.name(), atlas_tick::kQpCapsuleName) != 0) {
      throw nb::value_error("qp_controller must be a WalkingTickCore.capsule()");
    }
    const auto* qp_api = static_cast<const atlas_tick::ControllerQpTickApi*>(qp_controller.data());
    if (qp_api->version != atlas_tick::kApiVersion) throw nb::value_error("the controller QP tick's API version differs");
    const double previous = time_or_nan(previous_time_s);
    const std::vector<atlas_sim::Push> p = checked_pushes(pushes);
    const atlas_sim::Effects effects = hooked(sensor_effects, actuator, ticks);
    log_.resize(static_cast<std::size_t>(ticks) / static_cast<std::size_t>(qp_period) + 1);
    atlas_sim::QpTicks qp{qp_api, qp_period, qp_first, log_.data(), check_fall ? &fall_ : nullptr};
    atlas_sim::LoopResult r;
    {
      nb::gil_scoped_release release;
      r = atlas_sim::run_ticks(m_, d_, g_, ticks, previous, pushing, p, *api, effects, qp);
    }
    mujoco_s_ += r.mujoco_s;
    auto* rows = new double[5 * static_cast<std::size_t>(r.qp_ticks)];
    for (int k = 0; k < r.qp_ticks; ++k) {
      const atlas_tick::QpTickLog& row = log_[k];
      double* out = rows + 5 * k;
      out[0] = row.time_s;
      out[1] = row.icp[0], out[2] = row.icp[1], out[3] = row.icp_des[0], out[4] = row.icp_des[1];
    }
    nb::capsule owner(rows, [](void* q) noexcept { delete[] static_cast<double*>(q); });
    nb::ndarray<nb::numpy, double> log(rows, {static_cast<std::size_t>(r.qp_ticks), 5}, owner);
    return nb::make_tuple(r.ticks, r.last_readings_time_s, r.pushing, last_torque_array(r), log, r.last_qp,
                          stop_name(r.stop), stop_readings(r), r.error_message, r.last_tick_time_s);
  }

  // AtlasSimulation.has_fallen's rule for run_qp's check_fall: is_ground and is_sole by geom id.
  void set_fall_rule(int root_body, double min_com_height_m, nb::handle is_ground, nb::handle is_sole) {
    if (root_body < 0 || root_body >= m_->nbody) throw nb::value_error("root_body is outside the model");
    if (!std::isfinite(min_com_height_m)) throw nb::value_error("min_com_height_m must be finite");
    atlas_sim::FallRule rule;
    rule.root_body = root_body;
    rule.min_com_height_m = min_com_height_m;
    rule.is_ground = geom_mask(is_ground, "is_ground");
    rule.is_sole = geom_mask(is_sole, "is_sole");
    fall_ = std::move(rule);
  }

  // AtlasSimulation.has_fallen now, by the rule set_fall_rule gave (for the tests).
  bool has_fallen() const {
    if (fall_.is_ground.empty()) throw nb::value_error("has_fallen before set_fall_rule");
    return atlas_sim::has_fallen(d_, fall_);
  }

  // AtlasSimulation.readings now, written into out (kReadingsSize float64: an array NumPy allocated is cheaper
  // than one exported from here).
  void sense_into(nb::handle out, nb::handle previous_time_s, atlas_sim::SensorEffectsCore* sensor_effects) {
    double* dst = writable(out, "out", atlas_tick::kReadingsSize);
    const atlas_sim::Effects effects = hooked(sensor_effects, nullptr, 1);
    atlas_sim::sense(d_, g_, time_or_nan(previous_time_s), effects, dst);
  }

  // AtlasSimulation.step with this torque command (30 finite numbers): returns pushing.
  bool step(nb::handle torque, bool pushing, nb::handle pushes, atlas_sim::ActuatorCore* actuator) {
    const Array t = checked_torque(torque);
    double command[atlas_tick::kJoints];
    std::memcpy(command, t.data(), sizeof(command));
    const std::vector<atlas_sim::Push> p = checked_pushes(pushes);
    const atlas_sim::Effects effects = hooked(nullptr, actuator, 0);
    nb::gil_scoped_release release;
    return atlas_sim::step(m_, d_, command, pushing, p, effects, mujoco_s_);
  }

  // Wall seconds this loop has spent in mj_step (run and step), for the benchmarks' ratio to bare MuJoCo.
  double mujoco_seconds() const { return mujoco_s_; }

  // The readings ideal_readings gives now (for the tests: AtlasSimulation.ideal_readings' layout).
  nb::ndarray<nb::numpy, double> ideal() const {
    auto* out = new double[atlas_tick::kReadingsSize];
    atlas_sim::ideal_readings(d_, g_, out);
    nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    return nb::ndarray<nb::numpy, double>(out, {static_cast<std::size_t>(atlas_tick::kReadingsSize)}, owner);
  }

 private:
  // The per-tick hooks over these effects for ticks ticks (null: the effect off).
  atlas_sim::Effects hooked(atlas_sim::SensorEffectsCore* sensor_effects, atlas_sim::ActuatorCore* actuator, int ticks) {
    atlas_sim::Effects effects;
    hooks_.effects = sensor_effects != nullptr && sensor_effects->active() ? sensor_effects : nullptr;
    hooks_.actuator = actuator;
    if (hooks_.effects != nullptr) {
      // the noise for every tick up front (the facade's ensure_rows), so that no tick fails half-way
      if (!hooks_.effects->is_reset()) throw std::runtime_error("the sensor effects are not reset");
      if (hooks_.effects->ticks_available() < static_cast<std::size_t>(ticks)) {
        throw nb::value_error("the sensor effects hold noise for fewer ticks than asked (ensure_rows first)");
      }
      effects.sense = &sense_hook;
      effects.sense_self = &hooks_;
    }
    if (actuator != nullptr) {
      effects.actuate = &actuate_hook;
      effects.actuate_self = &hooks_;
    }
    return effects;
  }

  static const atlas_tick::ControllerTickApi* tick_api(nb::capsule controller) {
    if (std::strcmp(controller.name(), atlas_tick::kCapsuleName) != 0) {
      throw nb::value_error("controller must be a ControllerTickCore.capsule()");
    }
    const auto* api = static_cast<const atlas_tick::ControllerTickApi*>(controller.data());
    if (api->version != atlas_tick::kApiVersion) throw nb::value_error("the controller tick's API version differs");
    return api;
  }

  // The readings of the tick a run stopped at before its end, or None.
  static nb::object stop_readings(const atlas_sim::LoopResult& r) {
    if (r.stop == atlas_sim::Stop::kNone || r.stop == atlas_sim::Stop::kFell) return nb::none();
    auto* values = new double[atlas_tick::kReadingsSize];
    std::memcpy(values, r.stop_readings.data(), sizeof(double) * atlas_tick::kReadingsSize);
    nb::capsule owner(values, [](void* q) noexcept { delete[] static_cast<double*>(q); });
    return nb::cast(nb::ndarray<nb::numpy, double>(values, {static_cast<std::size_t>(atlas_tick::kReadingsSize)}, owner));
  }

  static const char* stop_name(atlas_sim::Stop stop) {
    switch (stop) {
      case atlas_sim::Stop::kNone: return "none";
      case atlas_sim::Stop::kNotArmed: return "not_armed";
      case atlas_sim::Stop::kEvent: return "event";
      case atlas_sim::Stop::kToRecord: return "to_record";
      case atlas_sim::Stop::kFell: return "fell";
      case atlas_sim::Stop::kBadReadings: return "bad_readings";
      case atlas_sim::Stop::kFailed: return "failed";
    }
    return "none";
  }

  std::vector<char> geom_mask(nb::handle obj, const char* name) const {
    nb::ndarray<const bool, nb::ndim<1>, nb::c_contig, nb::device::cpu> a;
    if (!nb::try_cast(obj, a, false) || a.shape(0) != static_cast<std::size_t>(m_->ngeom)) {
      throw nb::value_error((std::string(name) + " must be a bool array of one entry per geom").c_str());
    }
    return std::vector<char>(a.data(), a.data() + a.shape(0));
  }

  static double time_or_nan(nb::handle t) { return t.is_none() ? std::nan("") : nb::cast<double>(t); }

  static double* writable(nb::handle obj, const char* name, std::size_t size) {
    nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> a;
    if (!nb::try_cast(obj, a, false) || a.shape(0) != size) {
      throw nb::value_error((std::string(name) + " must be a writable C-contiguous float64 array of shape (" +
                             std::to_string(size) + ",)").c_str());
    }
    return a.data();
  }

  static Array checked_torque(nb::handle torque) {
    Array t;
    if (!nb::try_cast(torque, t, false) || t.ndim() != 1 || t.shape(0) != atlas_tick::kJoints) {
      throw nb::value_error("torque command must be 30 finite numbers");
    }
    for (int i = 0; i < atlas_tick::kJoints; ++i) {
      if (!std::isfinite(t.data()[i])) throw nb::value_error("torque command must be 30 finite numbers");
    }
    return t;
  }

  std::vector<atlas_sim::Push> checked_pushes(nb::handle pushes) const {
    Array a;
    if (!nb::try_cast(pushes, a, false) || a.ndim() != 2 || a.shape(1) != 6) {
      throw nb::value_error("pushes must be a float64 array of shape (k, 6): body, start_s, duration_s, force_n");
    }
    std::vector<atlas_sim::Push> out;
    for (std::size_t k = 0; k < a.shape(0); ++k) {
      const double* row = a.data() + 6 * k;
      for (int i = 0; i < 6; ++i) {
        if (!std::isfinite(row[i])) throw nb::value_error("pushes must be finite");
      }
      const int body = static_cast<int>(row[0]);
      if (body != row[0] || body < 0 || body >= m_->nbody) throw nb::value_error("pushes name a body outside the model");
      out.push_back({body, row[1], row[2], {row[3], row[4], row[5]}});
    }
    return out;
  }

  static nb::ndarray<nb::numpy, double> last_torque_array(const atlas_sim::LoopResult& r) {
    auto* out = new double[atlas_tick::kJoints];
    for (int i = 0; i < atlas_tick::kJoints; ++i) out[i] = r.last_torque[i];
    nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    return nb::ndarray<nb::numpy, double>(out, {static_cast<std::size_t>(atlas_tick::kJoints)}, owner);
  }

  nb::object model_obj_, data_obj_;
  mjModel* m_;
  mjData* d_;
  atlas_sim::Gathers g_;
  Hooks hooks_;
  double mujoco_s_ = 0.0;
  std::vector<atlas_tick::QpTickLog> log_;
  atlas_sim::FallRule fall_;
};

}  // namespace

void bind_physics_loop(nb::module_& m) {
  nb::class_<PhysicsLoop>(m, "PhysicsLoop")
      .def(nb::init<nb::object, nb::object, nb::handle, nb::handle, nb::handle>(), "model"_a, "data"_a, "qpos_gather"_a,
           "qvel_gather"_a, "sensor_gather"_a,
           "The ticks between QP ticks over this MjModel and MjData (AtlasSimulation's gathers).")
      .def("run", &PhysicsLoop::run, "ticks"_a, "previous_time_s"_a.none(), "pushing"_a, "pushes"_a, "controller"_a,
           "sensor_effects"_a.none(), "actuator"_a.none(),
           "Run ticks ticks: (ticks run, the last readings' time, pushing, the controller's last torque, why it "
           "stopped: 'none', or at a tick the controller refused 'bad_readings' or 'failed', that tick's readings "
           "or None, the controller's message, the time of the last tick run to its end). sensor_effects (SensorEffectsCore) and actuator (ActuatorCore): None "
           "when the effect is off.")
      .def("run_qp", &PhysicsLoop::run_qp, "ticks"_a, "previous_time_s"_a.none(), "pushing"_a, "pushes"_a,
           "controller"_a, "qp_controller"_a, "qp_period"_a, "qp_first"_a, "check_fall"_a, "sensor_effects"_a.none(),
           "actuator"_a.none(),
           "run with the QP ticks by qp_controller (a WalkingTickCore.capsule()) every qp_period ticks from qp_first, "
           "the fall rule after each when check_fall: (ticks run, the last readings' time, pushing, the last torque, "
           "the QP ticks' (n, 5) time, icp and icp_des, whether the last tick run was a QP tick, why it stopped: 'none', "
           "'fell', or at a tick 'not_armed', 'event', 'to_record', 'bad_readings' or 'failed', that tick's readings "
           "or None, the controller's message, the time of the last tick run to its end).")
      .def("set_fall_rule", &PhysicsLoop::set_fall_rule, "root_body"_a, "min_com_height_m"_a, "is_ground"_a, "is_sole"_a,
           "AtlasSimulation.has_fallen's rule for run_qp: the root body's subtree CoM height, the geoms by id.")
      .def("has_fallen", &PhysicsLoop::has_fallen, "The fall rule set_fall_rule gave, now.")
      .def("sense_into", &PhysicsLoop::sense_into, "out"_a, "previous_time_s"_a.none(), "sensor_effects"_a.none(),
           "AtlasSimulation.readings now, as one array, into out (the effects' noise for one tick ensured first).")
      .def("step", &PhysicsLoop::step, "torque"_a, "pushing"_a, "pushes"_a, "actuator"_a.none(),
           "AtlasSimulation.step with this torque command: pushing after it.")
      .def("ideal_readings", &PhysicsLoop::ideal, "AtlasSimulation.ideal_readings now, as one array.")
      .def_prop_ro("mujoco_seconds", &PhysicsLoop::mujoco_seconds,
                   "Wall seconds spent in mj_step by run and step since this loop was made (benchmarks).");
}
