// The Python module sightline (docs/python.md): scenarios as objects, flights with their logs
// as numpy arrays, campaigns on all cores without the GIL, the paper's NMPC step by step, and
// Python controllers flown in the closed loop through a trampoline of sightline::Controller.
// One translation unit on purpose (compile time): the solvers are the library's
// (solvers/paper_rti_solver.hpp), so nothing heavy is instantiated here.
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl_bind.h>

#include <sightline/sim/campaign.hpp>
#include <sightline/sim/controller.hpp>
#include <sightline/sim/flight.hpp>
#include <sightline/sim/nmpc_controller.hpp>
#include <sightline/sim/replay.hpp>
#include <sightline/sim/scenario.hpp>
#include <sightline/solvers/paper_rti_solver.hpp>
#include <sightline/version.hpp>

#include "campaign_table.hpp"  // examples/: the tool's table.md

namespace py = pybind11;
using namespace sightline;
using namespace pybind11::literals;

// The boxes as a list that can be changed in place (s.obstacles[0].center[2] = 1.0).
PYBIND11_MAKE_OPAQUE(std::vector<sightline::BoxObstacle>)

namespace {

using Nmpc = NmpcController<PaperOcp>;
using State = QuadrotorModel::State;
using Input = QuadrotorModel::Input;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

py::exception<InvalidArgument>* invalid_argument_type = nullptr;  // sightline.InvalidArgument
py::exception<ScenarioError>* scenario_error_type = nullptr;      // sightline.ScenarioError

/// An enum with its C++ names, constructible from (and assignable as) those strings; an
/// unknown string is a ValueError naming the enum, the string and the choices.
template <class E>
py::enum_<E> bind_enum(py::module_& m, const char* name, std::vector<E> values) {
  py::enum_<E> e(m, name);
  std::string choices;
  for (E v : values) {
    e.value(std::string(to_string(v)).c_str(), v);
    choices += (choices.empty() ? "" : ", ") + std::string(to_string(v));
  }
  e.def(py::init([name = std::string(name), values, choices](const std::string& s) {
          for (E v : values)
            if (to_string(v) == s) return v;
          throw InvalidArgument(name, fmt::format("'{}'", s), fmt::format("must be one of {}", choices));
        }),
        py::arg("name"));
  e.attr("__str__") = py::cpp_function([](E v) { return std::string(to_string(v)); }, py::is_method(e));
  return e;
}

/// A read-write field: the getter returns a reference (pybind11 makes it reference_internal), so
/// that Eigen members are writable numpy views into the object (s.vehicle.start[2] = 0.5).
template <class C, class T>
auto field_ref(T C::*member) {
  return [member](C& o) -> T& { return o.*member; };
}
template <class C, class T>
auto field_assign(T C::*member) {
  return [member](C& o, const T& v) { o.*member = v; };
}

/// .def_property of a read-write field through field_ref/field_assign (keeps the bindings one line each).
#define SIGHTLINE_PY_RW(Class, field) def_property(#field, field_ref(&Class::field), field_assign(&Class::field))

/// The enum's value from its name (ValueError naming `field` and the choices) or from itself.
template <class E>
E enum_from(const py::object& v, const char* field) {
  if (py::isinstance<py::str>(v)) {
    const std::string s = v.cast<std::string>();
    std::string choices;
    for (const auto item : py::type::of<E>().attr("__members__").template cast<py::dict>()) {
      const std::string name = py::str(item.first);
      if (name == s) return py::cast<E>(item.second);
      choices += (choices.empty() ? "" : ", ") + name;
    }
    throw InvalidArgument(field, fmt::format("'{}'", s), fmt::format("must be one of {}", choices));
  }
  return v.cast<E>();
}

/// A scenario's enum field, assignable as the enum or as its name (s.controller.obstacle_mode = "hard").
template <class C, class E>
void enum_field(py::class_<C>& c, const char* name, E C::*member, const char* field) {
  c.def_property(
      name, [member](const C& o) { return o.*member; },
      [member, field](C& o, const py::object& v) { o.*member = enum_from<E>(v, field); });
}

// ------------------------------------------------------------------ observations

/// An Observation that owns its detections (the C++ one's span is valid for the call only).
struct PyObservation {
  double t = 0.0;
  State state = State::Zero();
  Goal goal{};
  bool new_goal = false;
  Vector3 target = Vector3::Zero();
  std::vector<Obstacle> obstacles;

  static PyObservation of(const Observation& o) {
    PyObservation p;
    p.t = o.t;
    p.state = o.state;
    p.goal = o.goal;
    p.new_goal = o.new_goal;
    p.target = o.target;
    p.obstacles.assign(o.obstacles.begin(), o.obstacles.end());
    return p;
  }
  /// A view for the C++ side, valid while this object lives.
  [[nodiscard]] Observation view() const {
    Observation o;
    o.t = t;
    o.state = state;
    o.goal = goal;
    o.new_goal = new_goal;
    o.target = target;
    o.obstacles = std::span<const Obstacle>(obstacles.data(), obstacles.size());
    return o;
  }
};

/// What a flight's controller sees of the scenario's boxes without noise (sim/flight.cpp's
/// detections with sigma = 0): for observations built by hand.
PyObservation scenario_observation(const Scenario& s, const State& state, const Goal& goal, double t, bool new_goal) {
  PyObservation p;
  p.t = t;
  p.state = state;
  p.goal = goal;
  p.new_goal = new_goal;
  p.target = s.target.position;
  for (const BoxObstacle& b : s.obstacles) p.obstacles.push_back(static_detection(s, b, b.center));
  return p;
}

// ------------------------------------------------------------------ controllers

/// The trampoline: a Python subclass of sightline.Controller flown by the C++ loop. Each call
/// takes the GIL. A Python exception (or a bad return value) does not leave the C++ loop: it is
/// kept, the step answers a NaN command (the flight ends there as non_finite_command), and
/// fly() raises RuntimeError from it once the flight is over.
class PyController : public Controller {
 public:
  void reset(const Observation& first) override {
    py::gil_scoped_acquire gil;
    if (error_) return;
    try {
      py::function f = py::get_override(static_cast<const Controller*>(this), "reset");
      if (f) f(PyObservation::of(first));
    } catch (py::error_already_set& e) {
      keep(std::move(e), "reset", first.t);
    } catch (const std::exception& e) {
      keep(e, "reset", first.t);
    }
  }

  const ControlResult& step(const Observation& obs) override {
    py::gil_scoped_acquire gil;
    if (!error_) {
      try {
        py::function f = py::get_override(static_cast<const Controller*>(this), "step");
        if (!f) throw std::runtime_error("sightline.Controller subclass does not define step(obs)");
        const py::object r = f(PyObservation::of(obs));
        if (py::isinstance<ControlResult>(r)) {
          result_ = r.cast<ControlResult>();
        } else {
          result_ = ControlResult{};
          result_.command = r.cast<Input>();  // any sequence of 4 numbers
        }
        return result_;
      } catch (py::error_already_set& e) {
        keep(std::move(e), "step", obs.t);
      } catch (const std::exception& e) {
        keep(e, "step", obs.t);
      }
    }
    result_ = ControlResult{};
    result_.command.setConstant(kNaN);
    result_.status = SolverStatus::invalid_input;
    result_.source = CommandSource::hover;
    return result_;
  }

  [[nodiscard]] std::optional<Vector3> planned_position(double lead_time) const override {
    py::gil_scoped_acquire gil;
    auto* self = const_cast<PyController*>(this);
    if (error_) return std::nullopt;
    try {
      py::function f = py::get_override(static_cast<const Controller*>(this), "planned_position");
      if (!f) return std::nullopt;
      const py::object r = f(lead_time);
      if (r.is_none()) return std::nullopt;
      return r.cast<Vector3>();
    } catch (py::error_already_set& e) {
      self->keep(std::move(e), "planned_position", kNaN);
    } catch (const std::exception& e) {
      self->keep(e, "planned_position", kNaN);
    }
    return std::nullopt;
  }

  /// Raises RuntimeError (from the kept exception, with the flight's log as .log) if a call
  /// failed; clears it. GIL held.
  void raise_kept(const FlightLog& log) {
    if (!error_) return;
    py::error_already_set e = std::move(*error_);
    error_.reset();
    py::raise_from(e, PyExc_RuntimeError, where_.c_str());
    PyObject *type = nullptr, *value = nullptr, *trace = nullptr;
    PyErr_Fetch(&type, &value, &trace);
    PyErr_NormalizeException(&type, &value, &trace);
    if (value != nullptr) py::handle(value).attr("log") = py::cast(log);
    PyErr_Restore(type, value, trace);
    throw py::error_already_set();
  }
  void clear_kept() { error_.reset(); }

 private:
  void keep(py::error_already_set&& e, const char* method, double t) {
    where_ = std::isfinite(t)
                 ? fmt::format("controller.{}() raised at t = {:.2f} s; the flight stopped there", method, t)
                 : fmt::format("controller.{}() raised; the flight stopped there", method);
    error_.emplace(std::move(e));
  }
  void keep(const std::exception& e, const char* method, double t) {
    PyErr_SetString(PyExc_TypeError, e.what());
    keep(py::error_already_set(), method, t);
  }

  std::optional<py::error_already_set> error_;
  std::string where_;
  ControlResult result_{};
};

/// The Flight owns its controller; a controller from Python is owned by Python. This one
/// forwards to it for the flight's duration.
class Borrowed final : public Controller {
 public:
  explicit Borrowed(Controller& c) : c_(c) {}
  void reset(const Observation& first) override { c_.reset(first); }
  const ControlResult& step(const Observation& obs) override { return c_.step(obs); }
  [[nodiscard]] std::optional<Vector3> planned_position(double lead_time) const override {
    return c_.planned_position(lead_time);
  }

 private:
  Controller& c_;
};

/// The goal, the target and the detections into the NMPC's problem (NmpcController's own
/// apply(), for the step-by-step use: prepare() and feedback() separately).
void observe(Nmpc& c, const PyObservation& obs) {
  PaperOcp& ocp = c.solver().ocp();
  for (std::size_t i = 0; i < obs.obstacles.size(); ++i) obs.obstacles[i].validate(fmt::format("obstacles[{}]", i));
  if (obs.new_goal) ocp.term<NavigationCost>().set_reference(hover_state(obs.goal.position, obs.goal.yaw));
  ocp.set_target(obs.target);
  ocp.set_obstacles(std::span<const Obstacle>(obs.obstacles.data(), obs.obstacles.size()));
}

/// Nine numbers (x, y, z, vx, vy, vz, roll, pitch, yaw) from any sequence; ValueError naming `field` otherwise.
State state_of(const py::object& x, const char* field) {
  const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(x);
  if (!a || a.size() != 9)
    throw InvalidArgument(field, a ? fmt::format("{} numbers", a.size()) : std::string(py::str(x)),
                          "must be the 9 states (x, y, z, vx, vy, vz, roll, pitch, yaw)");
  return Eigen::Map<const State>(a.data());
}

RtiSolver<PaperOcp>& rti_of(Nmpc& c) {
  RtiSolver<PaperOcp>* r = c.rti();
  if (r == nullptr)
    throw InvalidArgument("controller.iterations_per_step", "> 1",
                          "prepare()/feedback() are the real-time iteration's (iterations_per_step = 1); use step()");
  return *r;
}

// ------------------------------------------------------------------ logs as numpy

template <class F>
py::array_t<double> column(const FlightLog& log, F f) {
  py::array_t<double> a(static_cast<py::ssize_t>(log.steps.size()));
  auto v = a.mutable_unchecked<1>();
  for (std::size_t i = 0; i < log.steps.size(); ++i) v(static_cast<py::ssize_t>(i)) = f(log.steps[i]);
  return a;
}
template <int N, class F>
py::array_t<double> columns(const FlightLog& log, F f) {
  py::array_t<double> a({static_cast<py::ssize_t>(log.steps.size()), static_cast<py::ssize_t>(N)});
  auto v = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < log.steps.size(); ++i) {
    const Vector<N> x = f(log.steps[i]);
    for (int j = 0; j < N; ++j) v(static_cast<py::ssize_t>(i), j) = x[j];
  }
  return a;
}
template <class F>
py::array_t<int> int_column(const FlightLog& log, F f) {
  py::array_t<int> a(static_cast<py::ssize_t>(log.steps.size()));
  auto v = a.mutable_unchecked<1>();
  for (std::size_t i = 0; i < log.steps.size(); ++i) v(static_cast<py::ssize_t>(i)) = f(log.steps[i]);
  return a;
}
template <class F>
py::object string_column(const FlightLog& log, F f) {
  py::list l;
  for (const StepRecord& s : log.steps) l.append(std::string(to_string(f(s))));
  return py::module_::import("numpy").attr("array")(l, "dtype"_a = "U");
}

using ColumnMaker = py::object (*)(const FlightLog&);
#define SIGHTLINE_PY_COLUMN(kind, field) \
  [](const FlightLog& l) -> py::object { return kind(l, [](const StepRecord& s) { return s.field; }); }

/// Every per-step column, named as the StepRecord fields (and log.csv's columns where they match).
const std::vector<std::pair<const char*, ColumnMaker>>& log_column_makers() {
  static const std::vector<std::pair<const char*, ColumnMaker>> makers = {
      {"t", SIGHTLINE_PY_COLUMN(column, t)},
      {"goal", SIGHTLINE_PY_COLUMN(int_column, goal)},
      {"phase", SIGHTLINE_PY_COLUMN(string_column, phase)},
      {"position", SIGHTLINE_PY_COLUMN(columns<3>, position)},
      {"velocity", SIGHTLINE_PY_COLUMN(columns<3>, velocity)},
      {"euler", SIGHTLINE_PY_COLUMN(columns<3>, euler)},
      {"command", SIGHTLINE_PY_COLUMN(columns<4>, command)},
      {"status", SIGHTLINE_PY_COLUMN(string_column, status)},
      {"source", SIGHTLINE_PY_COLUMN(string_column, source)},
      {"qp_iterations", SIGHTLINE_PY_COLUMN(int_column, qp_iterations)},
      {"emergency", SIGHTLINE_PY_COLUMN(string_column, emergency)},
      {"compute_us", SIGHTLINE_PY_COLUMN(column, compute_us)},
      {"pixel", SIGHTLINE_PY_COLUMN(columns<2>, pixel)},
      {"target_depth", SIGHTLINE_PY_COLUMN(column, target_depth)},
      {"torque_norm", SIGHTLINE_PY_COLUMN(column, torque_norm)},
      {"thrust_g", SIGHTLINE_PY_COLUMN(column, thrust_g)},
      {"static_distance", SIGHTLINE_PY_COLUMN(column, static_distance)},
      {"dynamic_distance", SIGHTLINE_PY_COLUMN(column, dynamic_distance)},
      {"static_clearance", SIGHTLINE_PY_COLUMN(column, static_clearance)},
      {"dynamic_clearance", SIGHTLINE_PY_COLUMN(column, dynamic_clearance)},
      {"ground_clearance", SIGHTLINE_PY_COLUMN(column, ground_clearance)},
      {"goal_distance", SIGHTLINE_PY_COLUMN(column, goal_distance)},
      {"dynamic_position", SIGHTLINE_PY_COLUMN(columns<3>, dynamic_position)},
  };
  return makers;
}
#undef SIGHTLINE_PY_COLUMN

py::dict log_columns(const FlightLog& log) {
  py::dict d;
  for (const auto& [name, make] : log_column_makers()) d[name] = make(log);
  return d;
}

/// fly(): the flight, without the GIL while the C++ loop runs (a Python controller takes it
/// back at each of its calls).
FlightLog fly_py(const Scenario& scenario, std::optional<std::uint64_t> seed, py::object controller,
                 std::optional<std::string> replay, std::int64_t max_steps) {
  const std::uint64_t sd = seed ? *seed : scenario.seed;
  Controller* c = controller.is_none() ? nullptr : controller.cast<Controller*>();
  auto* pyc = dynamic_cast<PyController*>(c);
  if (pyc != nullptr) pyc->clear_kept();
  std::ofstream replay_file;
  if (replay) {
    replay_file.open(*replay, std::ios::binary);
    if (!replay_file) throw InvalidArgument("replay", *replay, "cannot be written");
  }
  FlightLog log;
  {
    Flight flight = c ? Flight(scenario, sd, std::make_unique<Borrowed>(*c)) : Flight(scenario, sd);
    std::optional<PlanRecorder> plans;
    if (replay) flight.add_observer(plans.emplace(flight.controller(), flight.scenario()));
    FlightRunOptions o;
    o.max_steps = max_steps;
    {
      py::gil_scoped_release nogil;
      log = flight.run(o);
    }
    if (pyc != nullptr) pyc->raise_kept(log);
    if (replay) {
      write_replay_html(replay_file, flight.scenario(), log, plans->plans());
      replay_file.close();
      if (!replay_file) throw std::runtime_error(fmt::format("replay: cannot write {}", *replay));
    }
  }
  return log;
}

// ------------------------------------------------------------------ campaigns

/// A campaign's rows, results and tables, as sightline_campaign writes them.
struct CampaignRun {
  std::vector<CampaignRow> rows;
  std::vector<FlightResult> results;
  int table = 0;
  Scenario base;

  [[nodiscard]] std::vector<RowSummary> summaries() const {
    return sightline_tools::row_summaries(rows.size(), results);
  }
  [[nodiscard]] std::string flights_csv() const { return campaign_csv(rows, results); }
  [[nodiscard]] std::string table_md() const {
    return sightline_tools::markdown_table(rows, summaries(), table, base);
  }
};

CampaignRun campaign_py(py::object what, int flights, int threads, int table, std::pair<int, int> shard,
                        py::object progress) {
  CampaignRun run;
  run.table = table;
  if (py::isinstance<Scenario>(what)) {
    run.base = what.cast<Scenario>();
    run.rows = table != 0 ? sightline_tools::table_rows(run.base, table)
                          : std::vector<CampaignRow>{{run.base.name, run.base}};
  } else {
    if (table != 0) throw InvalidArgument("table", fmt::format("{}", table), "needs one scenario, not rows");
    for (const py::handle& h : what) {
      if (py::isinstance<CampaignRow>(h)) {
        run.rows.push_back(h.cast<CampaignRow>());
      } else {
        const auto t = h.cast<std::pair<std::string, Scenario>>();  // (label, scenario)
        run.rows.push_back({t.first, t.second});
      }
    }
    if (run.rows.empty()) throw InvalidArgument("rows", "[]", "must hold at least one row");
    run.base = run.rows.front().scenario;
  }
  if (table != 0 && table != 1 && table != 2)
    throw InvalidArgument("table", fmt::format("{}", table), "must be 0 (the scenario as one row), 1 or 2");
  sightline_tools::csv_safe_labels(run.rows);
  CampaignOptions o;
  o.flights = flights;
  o.threads = threads;
  o.shard_index = shard.first;
  o.shard_count = shard.second;
  // progress(done, total), about five times a second from this thread, with the GIL; an
  // exception in it is raised once the campaign is over (the flights are not stopped).
  std::optional<py::error_already_set> progress_error;
  if (!progress.is_none())
    o.progress = [&progress, &progress_error](int done, int total) {
      py::gil_scoped_acquire gil;
      if (progress_error) return;
      try {
        progress(done, total);
      } catch (py::error_already_set& e) {
        progress_error.emplace(std::move(e));
      }
    };
  {
    py::gil_scoped_release nogil;
    run.results = run_campaign(run.rows, o);
  }
  if (progress_error) throw std::move(*progress_error);
  return run;
}

}  // namespace

PYBIND11_MODULE(_sightline, m) {
  m.doc() = "Sightline: perception-aware NMPC for quadrotors (docs/python.md)";
  m.attr("__version__") = std::string(version());

  // C++ InvalidArgument -> sightline.InvalidArgument (a ValueError) with the same message and
  // .field; a bad scenario file -> sightline.ScenarioError (a ValueError) with .file and .key.
  // Leaked on purpose: a static py::object would be released after the interpreter is gone.
  invalid_argument_type = new py::exception<InvalidArgument>(m, "InvalidArgument", PyExc_ValueError);
  scenario_error_type = new py::exception<ScenarioError>(m, "ScenarioError", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InvalidArgument& e) {
      py::object x = py::handle(invalid_argument_type->ptr())(e.what());
      x.attr("field") = e.field();
      PyErr_SetObject(invalid_argument_type->ptr(), x.ptr());
    } catch (const ScenarioError& e) {
      py::object x = py::handle(scenario_error_type->ptr())(e.what());
      x.attr("file") = e.file();
      x.attr("key") = e.key();
      PyErr_SetObject(scenario_error_type->ptr(), x.ptr());
    }
  });

  // ---- enums (assignable as their names: s.controller.obstacle_mode = "hard")
  bind_enum<DirectionRule>(m, "DirectionRule",
                           {DirectionRule::sphere, DirectionRule::per_axis, DirectionRule::towards_vehicle});
  bind_enum<SpawnPlacement>(m, "SpawnPlacement", {SpawnPlacement::at_goal, SpawnPlacement::at_appearance});
  bind_enum<HessianModel>(m, "HessianModel", {HessianModel::gauss_newton, HessianModel::exact});
  bind_enum<QpFactorization>(m, "QpFactorization", {QpFactorization::riccati, QpFactorization::dense});
  bind_enum<QpMethod>(m, "QpMethod", {QpMethod::automatic, QpMethod::condensed, QpMethod::stagewise});
  bind_enum<ConstraintMode>(m, "ConstraintMode", {ConstraintMode::off, ConstraintMode::hard, ConstraintMode::soft});
  bind_enum<BodyShape>(m, "BodyShape", {BodyShape::sphere, BodyShape::firefly});
  bind_enum<AvoidanceShape>(m, "AvoidanceShape", {AvoidanceShape::inverse, AvoidanceShape::inverse_squared});
  bind_enum<SceneSampler>(m, "SceneSampler", {SceneSampler::fixed, SceneSampler::random});
  bind_enum<FlightPhase>(m, "FlightPhase", {FlightPhase::planning, FlightPhase::steady, FlightPhase::emergency});
  bind_enum<FailureReason>(m, "FailureReason",
                           {FailureReason::none, FailureReason::obstacle_collision, FailureReason::dynamic_collision,
                            FailureReason::ground_collision, FailureReason::goal_timeout,
                            FailureReason::non_finite_command});
  bind_enum<SolverStatus>(m, "SolverStatus",
                          {SolverStatus::solved, SolverStatus::max_iterations, SolverStatus::time_budget,
                           SolverStatus::qp_failed, SolverStatus::infeasible, SolverStatus::invalid_input});
  bind_enum<CommandSource>(m, "CommandSource", {CommandSource::optimal, CommandSource::previous_plan,
                                                CommandSource::fallback_solver, CommandSource::hover});
  bind_enum<QpStatus>(m, "QpStatus", {QpStatus::solved, QpStatus::max_iterations, QpStatus::primal_infeasible,
                                      QpStatus::not_convex, QpStatus::invalid_input});

  // ---- the scenario (sim/scenario.hpp); every field read-write, vectors as numpy views
  py::class_<BoxObstacle>(m, "BoxObstacle")
      .def(py::init([](std::string name, Vector3 center, Vector3 size) {
             return BoxObstacle{std::move(name), center, size};
           }),
           "name"_a = "", "center"_a = Vector3(Vector3::Zero()), "size"_a = Vector3(Vector3::Constant(0.2)))
      .SIGHTLINE_PY_RW(BoxObstacle, name)
      .SIGHTLINE_PY_RW(BoxObstacle, center)
      .SIGHTLINE_PY_RW(BoxObstacle, size)
      .def("__repr__", [](const BoxObstacle& b) {
        return fmt::format("BoxObstacle('{}', center=({}, {}, {}), size=({}, {}, {}))", b.name, b.center.x(),
                           b.center.y(), b.center.z(), b.size.x(), b.size.y(), b.size.z());
      });
  py::bind_vector<std::vector<BoxObstacle>>(m, "BoxObstacleList");
  py::implicitly_convertible<py::list, std::vector<BoxObstacle>>();

  py::class_<MultirotorParams>(m, "MultirotorParams")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(MultirotorParams, mass)
      .SIGHTLINE_PY_RW(MultirotorParams, inertia)
      .SIGHTLINE_PY_RW(MultirotorParams, arm_length)
      .SIGHTLINE_PY_RW(MultirotorParams, rotor0_angle)
      .SIGHTLINE_PY_RW(MultirotorParams, thrust_constant)
      .SIGHTLINE_PY_RW(MultirotorParams, moment_constant)
      .SIGHTLINE_PY_RW(MultirotorParams, max_rotor_speed)
      .SIGHTLINE_PY_RW(MultirotorParams, motor_time_constant_up)
      .SIGHTLINE_PY_RW(MultirotorParams, motor_time_constant_down);
  py::class_<AttitudeControllerParams>(m, "AttitudeControllerParams")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(AttitudeControllerParams, command_gain)
      .SIGHTLINE_PY_RW(AttitudeControllerParams, roll_pitch_kp)
      .SIGHTLINE_PY_RW(AttitudeControllerParams, roll_pitch_kd)
      .SIGHTLINE_PY_RW(AttitudeControllerParams, yaw_rate_kp);
  py::class_<VehicleSettings> vehicle_class(m, "VehicleSettings");
  vehicle_class
      .def(py::init<>())
      .SIGHTLINE_PY_RW(VehicleSettings, params)
      .SIGHTLINE_PY_RW(VehicleSettings, attitude)
      .SIGHTLINE_PY_RW(VehicleSettings, body_radius)
      .SIGHTLINE_PY_RW(VehicleSettings, start)
      .SIGHTLINE_PY_RW(VehicleSettings, start_yaw);
  py::class_<CameraSettings>(m, "CameraSettings")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(CameraSettings, fx)
      .SIGHTLINE_PY_RW(CameraSettings, fy)
      .SIGHTLINE_PY_RW(CameraSettings, cols)
      .SIGHTLINE_PY_RW(CameraSettings, rows)
      .SIGHTLINE_PY_RW(CameraSettings, cx)
      .SIGHTLINE_PY_RW(CameraSettings, cy)
      .SIGHTLINE_PY_RW(CameraSettings, p_BC)
      .SIGHTLINE_PY_RW(CameraSettings, pitch);
  py::class_<TargetSettings>(m, "TargetSettings")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(TargetSettings, position)
      .SIGHTLINE_PY_RW(TargetSettings, size);
  py::class_<FlightVolume>(m, "FlightVolume")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(FlightVolume, min)
      .SIGHTLINE_PY_RW(FlightVolume, max);
  py::class_<SceneSettings> scene_class(m, "SceneSettings");
  scene_class
      .def(py::init<>())
      .SIGHTLINE_PY_RW(SceneSettings, poles)
      .SIGHTLINE_PY_RW(SceneSettings, bars)
      .SIGHTLINE_PY_RW(SceneSettings, boxes)
      .SIGHTLINE_PY_RW(SceneSettings, pole_width)
      .SIGHTLINE_PY_RW(SceneSettings, pole_height)
      .SIGHTLINE_PY_RW(SceneSettings, bar_thickness)
      .SIGHTLINE_PY_RW(SceneSettings, bar_length)
      .SIGHTLINE_PY_RW(SceneSettings, box_size)
      .SIGHTLINE_PY_RW(SceneSettings, target_margin)
      .SIGHTLINE_PY_RW(SceneSettings, min_gap)
      .SIGHTLINE_PY_RW(SceneSettings, min_free_fraction);
  py::class_<GoalSettings>(m, "GoalSettings")
      .def(py::init<>())
      .def_property("list", field_ref(&GoalSettings::list), field_assign(&GoalSettings::list),
                    "(x, y) of each goal; assign a whole list (a copy is returned)")
      .SIGHTLINE_PY_RW(GoalSettings, count)
      .SIGHTLINE_PY_RW(GoalSettings, x_min)
      .SIGHTLINE_PY_RW(GoalSettings, x_max)
      .SIGHTLINE_PY_RW(GoalSettings, y_min)
      .SIGHTLINE_PY_RW(GoalSettings, y_max)
      .SIGHTLINE_PY_RW(GoalSettings, obstacle_margin)
      .SIGHTLINE_PY_RW(GoalSettings, start_at_random_goal)
      .SIGHTLINE_PY_RW(GoalSettings, period)
      .SIGHTLINE_PY_RW(GoalSettings, reach_tolerance);
  py::class_<DynamicObstacleSettings> dynamic_obstacle_class(m, "DynamicObstacleSettings");
  dynamic_obstacle_class
      .def(py::init<>())
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, enabled)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, delay)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, speed)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, size)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, lead_time)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, jump_fraction)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, min_appear_distance)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, jitter)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, min_goal_jump)
      .SIGHTLINE_PY_RW(DynamicObstacleSettings, weight);
  py::class_<NoiseSettings>(m, "NoiseSettings")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(NoiseSettings, position)
      .SIGHTLINE_PY_RW(NoiseSettings, velocity)
      .SIGHTLINE_PY_RW(NoiseSettings, attitude)
      .SIGHTLINE_PY_RW(NoiseSettings, obstacle);
  py::class_<SlackPenalty>(m, "SlackPenalty")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(SlackPenalty, l1)
      .SIGHTLINE_PY_RW(SlackPenalty, l2);
  py::class_<EllipsoidShaping>(m, "EllipsoidShaping")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(EllipsoidShaping, box_scale)
      .SIGHTLINE_PY_RW(EllipsoidShaping, body_radius)
      .SIGHTLINE_PY_RW(EllipsoidShaping, body_aspect)
      .SIGHTLINE_PY_RW(EllipsoidShaping, uncertainty_gain)
      .SIGHTLINE_PY_RW(EllipsoidShaping, velocity_time);
  py::class_<AttitudeModelTuning>(m, "AttitudeModelTuning")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(AttitudeModelTuning, tau_roll)
      .SIGHTLINE_PY_RW(AttitudeModelTuning, tau_pitch)
      .SIGHTLINE_PY_RW(AttitudeModelTuning, k_roll)
      .SIGHTLINE_PY_RW(AttitudeModelTuning, k_pitch);
  py::class_<SolverTuning> solver_class(m, "SolverTuning");
  solver_class
      .def(py::init<>())
      .SIGHTLINE_PY_RW(SolverTuning, tolerance)
      .SIGHTLINE_PY_RW(SolverTuning, time_budget_us)
      .SIGHTLINE_PY_RW(SolverTuning, ipopt_fallback)
      .SIGHTLINE_PY_RW(SolverTuning, ipopt_fallback_budget_s)
      .SIGHTLINE_PY_RW(SolverTuning, state_limit);
  py::class_<EmergencySettings>(m, "EmergencySettings")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(EmergencySettings, enabled)
      .SIGHTLINE_PY_RW(EmergencySettings, guesses)
      .SIGHTLINE_PY_RW(EmergencySettings, max_iterations)
      .SIGHTLINE_PY_RW(EmergencySettings, on_margin)
      .SIGHTLINE_PY_RW(EmergencySettings, offset)
      .SIGHTLINE_PY_RW(EmergencySettings, brake_time)
      .SIGHTLINE_PY_RW(EmergencySettings, feasibility_tolerance)
      .SIGHTLINE_PY_RW(EmergencySettings, time_budget_us);
  py::class_<ControllerTuning> controller_class(m, "ControllerTuning");
  controller_class
      .def(py::init<>())
      .SIGHTLINE_PY_RW(ControllerTuning, horizon)
      .SIGHTLINE_PY_RW(ControllerTuning, dt)
      .SIGHTLINE_PY_RW(ControllerTuning, control_period)
      .SIGHTLINE_PY_RW(ControllerTuning, iterations_per_step)
      .SIGHTLINE_PY_RW(ControllerTuning, compute_delay)
      .SIGHTLINE_PY_RW(ControllerTuning, delay_compensation)
      .SIGHTLINE_PY_RW(ControllerTuning, q_stage)
      .SIGHTLINE_PY_RW(ControllerTuning, q_terminal)
      .SIGHTLINE_PY_RW(ControllerTuning, r_input)
      .SIGHTLINE_PY_RW(ControllerTuning, perception_h)
      .SIGHTLINE_PY_RW(ControllerTuning, perception_h_terminal)
      .SIGHTLINE_PY_RW(ControllerTuning, u_lb)
      .SIGHTLINE_PY_RW(ControllerTuning, u_ub)
      .SIGHTLINE_PY_RW(ControllerTuning, obstacle_penalty)
      .SIGHTLINE_PY_RW(ControllerTuning, obstacle_sweep)
      .SIGHTLINE_PY_RW(ControllerTuning, speed_margin)
      .SIGHTLINE_PY_RW(ControllerTuning, d_min)
      .SIGHTLINE_PY_RW(ControllerTuning, static_weight)
      .SIGHTLINE_PY_RW(ControllerTuning, shaping)
      .SIGHTLINE_PY_RW(ControllerTuning, solver)
      .SIGHTLINE_PY_RW(ControllerTuning, attitude_model)
      .SIGHTLINE_PY_RW(ControllerTuning, emergency);
  py::class_<DurationSettings>(m, "DurationSettings")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(DurationSettings, plant_dt)
      .SIGHTLINE_PY_RW(DurationSettings, planning_window)
      .SIGHTLINE_PY_RW(DurationSettings, emergency_window);
  enum_field(vehicle_class, "collision_body", &VehicleSettings::collision_body, "vehicle.collision_body");
  enum_field(dynamic_obstacle_class, "direction", &DynamicObstacleSettings::direction, "dynamic_obstacle.direction");
  enum_field(dynamic_obstacle_class, "placement", &DynamicObstacleSettings::placement, "dynamic_obstacle.placement");
  enum_field(scene_class, "sampler", &SceneSettings::sampler, "scene.sampler");
  enum_field(solver_class, "hessian", &SolverTuning::hessian, "controller.solver.hessian");
  enum_field(solver_class, "qp_factorization", &SolverTuning::qp_factorization, "controller.solver.qp_factorization");
  enum_field(solver_class, "qp_method", &SolverTuning::qp_method, "controller.solver.qp_method");
  enum_field(controller_class, "obstacle_mode", &ControllerTuning::obstacle_mode, "controller.obstacle_mode");
  enum_field(controller_class, "avoidance_shape", &ControllerTuning::avoidance_shape, "controller.avoidance_shape");
  py::class_<Scenario>(m, "Scenario",
                       "A closed-loop experiment (sim/scenario.hpp). Scenario() is the C++ default (no boxes); "
                       "default_scenario() is the paper's scene.")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(Scenario, name)
      .SIGHTLINE_PY_RW(Scenario, seed)
      .SIGHTLINE_PY_RW(Scenario, vehicle)
      .SIGHTLINE_PY_RW(Scenario, camera)
      .SIGHTLINE_PY_RW(Scenario, target)
      .SIGHTLINE_PY_RW(Scenario, volume)
      .SIGHTLINE_PY_RW(Scenario, scene)
      .SIGHTLINE_PY_RW(Scenario, obstacles)
      .SIGHTLINE_PY_RW(Scenario, goals)
      .SIGHTLINE_PY_RW(Scenario, dynamic_obstacle)
      .SIGHTLINE_PY_RW(Scenario, noise)
      .SIGHTLINE_PY_RW(Scenario, controller)
      .SIGHTLINE_PY_RW(Scenario, durations)
      .def("validate", &Scenario::validate,
           "Raises sightline.InvalidArgument (a ValueError) naming the bad field by its YAML path")
      .def("validate_feasibility", &Scenario::validate_feasibility)
      .def("to_yaml", [](const Scenario& s) { return to_yaml(s); })
      .def(
          "save",
          [](const Scenario& s, const std::string& path) {
            std::ofstream f(path, std::ios::binary);
            f << to_yaml(s);
            f.close();
            if (!f) throw std::runtime_error(fmt::format("{}: cannot write", path));
          },
          "path"_a, "Writes the YAML that load_scenario() reads back exactly")
      .def("copy", [](const Scenario& s) { return Scenario(s); })
      .def("__copy__", [](const Scenario& s) { return Scenario(s); })
      .def("__deepcopy__", [](const Scenario& s, py::dict) { return Scenario(s); })
      .def("__repr__", [](const Scenario& s) {
        return fmt::format("<sightline.Scenario '{}': {} boxes, seed {}>", s.name, s.obstacles.size(), s.seed);
      });
  m.def("default_scenario", &default_scenario, "The paper's reference scene");
  m.def("load_scenario", &load_scenario, "path"_a,
        "Reads a YAML scenario; sightline.ScenarioError (a ValueError) naming the file and key");
  m.def("parse_scenario", &parse_scenario, "yaml"_a, "origin"_a = "<string>");

  py::class_<Goal>(m, "Goal")
      .def(py::init([](Vector3 p, double yaw) { return Goal{p, yaw}; }), "position"_a = Vector3(Vector3::Zero()),
           "yaw"_a = 0.0)
      .SIGHTLINE_PY_RW(Goal, position)
      .SIGHTLINE_PY_RW(Goal, yaw);

  // ---- flights and their logs (sim/flight.hpp, sim/metrics.hpp)
  py::class_<PhaseTiming>(m, "PhaseTiming")
      .def_readonly("steps", &PhaseTiming::steps)
      .def_readonly("mean_us", &PhaseTiming::mean_us)
      .def_readonly("median_us", &PhaseTiming::median_us)
      .def_readonly("p99_us", &PhaseTiming::p99_us)
      .def_readonly("max_us", &PhaseTiming::max_us);
  py::class_<FlightMetrics>(m, "FlightMetrics")
      .def_readonly("failure", &FlightMetrics::failure)
      .def_readonly("failure_time", &FlightMetrics::failure_time)
      .def_readonly("steps", &FlightMetrics::steps)
      .def_readonly("goals_given", &FlightMetrics::goals_given)
      .def_readonly("goals_reached", &FlightMetrics::goals_reached)
      .def_readonly("avg_pixel_error", &FlightMetrics::avg_pixel_error)
      .def_readonly("max_pixel_error", &FlightMetrics::max_pixel_error)
      .def_readonly("avg_torque", &FlightMetrics::avg_torque)
      .def_readonly("avg_thrust_g", &FlightMetrics::avg_thrust_g)
      .def_readonly("min_clearance", &FlightMetrics::min_clearance)
      .def_readonly("fallback_count", &FlightMetrics::fallback_count)
      .def_readonly("failed_qp_count", &FlightMetrics::failed_qp_count)
      .def_readonly("emergency_solves", &FlightMetrics::emergency_solves)
      .def_property_readonly("failed", &FlightMetrics::failed)
      .def_property_readonly("timing", [](const FlightMetrics& f) {
        py::dict d;
        for (int p = 0; p < kNumFlightPhases; ++p)
          d[py::str(std::string(to_string(static_cast<FlightPhase>(p))))] = f.timing[static_cast<std::size_t>(p)];
        return d;
      });
  py::class_<FlightLog> log(m, "FlightLog", "A flight: per-step columns as numpy arrays, goals, spawns, metrics");
  log.def_readonly("seed", &FlightLog::seed)
      .def_readonly("failure", &FlightLog::failure)
      .def_readonly("failure_time", &FlightLog::failure_time)
      .def_readonly("metrics", &FlightLog::metrics)
      .def_property_readonly(
          "obstacles", [](const FlightLog& l) { return l.obstacles; },
          "The static boxes flown (a random scene's as drawn from the seed); a copy")
      .def("__len__", [](const FlightLog& l) { return l.steps.size(); })
      .def("columns", &log_columns, "Every per-step column in a dict of numpy arrays")
      .def_property_readonly("goals",
                             [](const FlightLog& l) {
                               py::list out;
                               for (const GoalRecord& g : l.goals)
                                 out.append(py::dict("position"_a = g.goal.position, "yaw"_a = g.goal.yaw,
                                                     "t_given"_a = g.t_given, "t_reached"_a = g.t_reached));
                               return out;
                             })
      .def_property_readonly("spawns", [](const FlightLog& l) {
        py::list out;
        for (const SpawnRecord& s : l.spawns)
          out.append(py::dict("t"_a = s.t, "position"_a = s.position, "velocity"_a = s.velocity, "size"_a = s.size));
        return out;
      });
  for (const auto& [name, make] : log_column_makers())
    log.def_property_readonly(name, make);
  m.def("fly", &fly_py, "scenario"_a, "seed"_a = py::none(), "controller"_a = py::none(), "replay"_a = py::none(),
        "max_steps"_a = -1,
        "Flies one flight (seed: the scenario's by default) with the paper's NMPC or `controller` (a "
        "sightline.Controller); replay: also write the flight's HTML replay page there");
  m.def("flight_csv", &flight_csv, "log"_a, "The log.csv that sightline_fly writes");
  m.def("flight_summary", &flight_summary, "log"_a);
  m.def(
      "write_replay",
      [](const std::string& path, const Scenario& s, const FlightLog& l) {
        std::ofstream f(path, std::ios::binary);
        if (!f) throw InvalidArgument("path", path, "cannot be written");
        write_replay_html(f, s, l);
      },
      "path"_a, "scenario"_a, "log"_a, "The replay page without the planned horizon (fly(replay=...) has it)");
  m.def("tuning_warnings", &tuning_warnings, "scenario"_a, "metrics"_a);

  // ---- campaigns (sim/campaign.hpp; tables: examples/campaign_table.hpp)
  py::class_<CampaignRow>(m, "CampaignRow")
      .def(py::init([](std::string label, Scenario s) { return CampaignRow{std::move(label), std::move(s)}; }),
           "label"_a, "scenario"_a)
      .SIGHTLINE_PY_RW(CampaignRow, label)
      .SIGHTLINE_PY_RW(CampaignRow, scenario);
  py::class_<FlightResult>(m, "FlightResult")
      .def_readonly("row", &FlightResult::row)
      .def_readonly("flight", &FlightResult::flight)
      .def_readonly("seed", &FlightResult::seed)
      .def_readonly("metrics", &FlightResult::metrics);
  py::class_<RowSummary>(m, "RowSummary")
      .def_readonly("flights", &RowSummary::flights)
      .def_readonly("failures", &RowSummary::failures)
      .def_readonly("failure_rate_pct", &RowSummary::failure_rate_pct)
      .def_readonly("avg_pixel_error", &RowSummary::avg_pixel_error)
      .def_readonly("max_pixel_error", &RowSummary::max_pixel_error)
      .def_readonly("worst_pixel_error", &RowSummary::worst_pixel_error)
      .def_readonly("avg_torque", &RowSummary::avg_torque)
      .def_readonly("avg_thrust_g", &RowSummary::avg_thrust_g)
      .def_readonly("min_clearance", &RowSummary::min_clearance)
      .def_readonly("fallbacks", &RowSummary::fallbacks)
      .def_readonly("failed_qps", &RowSummary::failed_qps)
      .def_property_readonly("by_reason", [](const RowSummary& s) {
        py::dict d;
        for (int r = 0; r < 6; ++r)
          d[py::str(std::string(to_string(static_cast<FailureReason>(r))))] = s.by_reason[static_cast<std::size_t>(r)];
        return d;
      });
  py::class_<CampaignRun>(m, "Campaign", "A campaign's rows and per-flight results, and its tables")
      .def_readonly("rows", &CampaignRun::rows)
      .def_readonly("results", &CampaignRun::results)
      .def_readonly("table", &CampaignRun::table)
      .def("summaries", &CampaignRun::summaries, "Each row's aggregate (failure rate, means)")
      .def("flights_csv", &CampaignRun::flights_csv, "sightline_campaign's flights.csv")
      .def("table_md", &CampaignRun::table_md, "sightline_campaign's table.md");
  m.def("campaign", &campaign_py, "rows"_a, "flights"_a, "threads"_a = 0, "table"_a = 0,
        "shard"_a = std::pair<int, int>{1, 1}, "progress"_a = py::none(),
        "Flies `flights` flights of each row on `threads` threads (0: all cores) without the GIL. rows: a "
        "Scenario (one row labelled by its name, or the paper's Table 1 or 2 with table=1/2), or a list of "
        "CampaignRow or (label, Scenario). Same seeds as sightline_campaign. progress: called with (done, "
        "total) about five times a second.");

  // ---- controllers (sim/controller.hpp, sim/nmpc_controller.hpp)
  py::class_<SolverTimings>(m, "SolverTimings")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(SolverTimings, linearize_us)
      .SIGHTLINE_PY_RW(SolverTimings, condense_us)
      .SIGHTLINE_PY_RW(SolverTimings, qp_us)
      .SIGHTLINE_PY_RW(SolverTimings, expand_us)
      .SIGHTLINE_PY_RW(SolverTimings, total_us);
  py::class_<ControlResult>(m, "ControlResult")
      .def(py::init([](Input command, SolverStatus status, CommandSource source, int qp_iterations) {
             ControlResult r;
             r.command = command;
             r.status = status;
             r.source = source;
             r.qp_iterations = qp_iterations;
             return r;
           }),
           "command"_a = Input(Input::Zero()), "status"_a = SolverStatus::solved, "source"_a = CommandSource::optimal,
           "qp_iterations"_a = 0)
      .SIGHTLINE_PY_RW(ControlResult, command)
      .SIGHTLINE_PY_RW(ControlResult, status)
      .SIGHTLINE_PY_RW(ControlResult, source)
      .SIGHTLINE_PY_RW(ControlResult, qp_iterations)
      .SIGHTLINE_PY_RW(ControlResult, timing);
  py::class_<Obstacle>(m, "Obstacle")
      .def(py::init<>())
      .SIGHTLINE_PY_RW(Obstacle, position)
      .SIGHTLINE_PY_RW(Obstacle, velocity)
      .SIGHTLINE_PY_RW(Obstacle, size)
      .SIGHTLINE_PY_RW(Obstacle, uncertainty)
      .SIGHTLINE_PY_RW(Obstacle, d_min)
      .SIGHTLINE_PY_RW(Obstacle, weight);
  py::class_<PyObservation>(m, "Observation",
                            "What a controller is told at one control step: state (x, y, z, vx, vy, vz, roll, pitch, "
                            "yaw), goal, new_goal, target, obstacles")
      .def(py::init([](double t, State state, Goal goal, bool new_goal, Vector3 target, std::vector<Obstacle> obs) {
             PyObservation p;
             p.t = t;
             p.state = state;
             p.goal = goal;
             p.new_goal = new_goal;
             p.target = target;
             p.obstacles = std::move(obs);
             return p;
           }),
           "t"_a = 0.0, "state"_a = State(State::Zero()), "goal"_a = Goal{}, "new_goal"_a = false,
           "target"_a = Vector3(Vector3::Zero()), "obstacles"_a = std::vector<Obstacle>{})
      .def_static("of_scenario", &scenario_observation, "scenario"_a, "state"_a, "goal"_a, "t"_a = 0.0,
                  "new_goal"_a = true, "The scenario's target and boxes as detected without noise")
      .SIGHTLINE_PY_RW(PyObservation, t)
      .SIGHTLINE_PY_RW(PyObservation, state)
      .SIGHTLINE_PY_RW(PyObservation, goal)
      .SIGHTLINE_PY_RW(PyObservation, new_goal)
      .SIGHTLINE_PY_RW(PyObservation, target)
      .SIGHTLINE_PY_RW(PyObservation, obstacles);

  py::class_<Controller, PyController>(m, "Controller",
                                       "Subclass in Python (call super().__init__()) and define reset(obs), "
                                       "step(obs) -> ControlResult or 4 numbers, optionally planned_position(lead)")
      .def(py::init<>())
      .def("reset", [](Controller& c, const PyObservation& o) { c.reset(o.view()); }, "obs"_a)
      .def(
          "step", [](Controller& c, const PyObservation& o) { return c.step(o.view()); }, "obs"_a)
      .def("planned_position", &Controller::planned_position, "lead_time"_a);

  py::class_<RtiSummary<4>>(m, "SolverSummary")
      .def_readonly("status", &RtiSummary<4>::status)
      .def_readonly("source", &RtiSummary<4>::source)
      .def_readonly("qp_status", &RtiSummary<4>::qp_status)
      .def_readonly("command", &RtiSummary<4>::command)
      .def_readonly("sqp_iterations", &RtiSummary<4>::sqp_iterations)
      .def_readonly("qp_iterations", &RtiSummary<4>::qp_iterations)
      .def_readonly("active_set_changes", &RtiSummary<4>::active_set_changes)
      .def_readonly("objective", &RtiSummary<4>::objective)
      .def_readonly("stationarity", &RtiSummary<4>::stationarity)
      .def_readonly("defect", &RtiSummary<4>::defect)
      .def_readonly("constraint_violation", &RtiSummary<4>::constraint_violation)
      .def_readonly("max_slack", &RtiSummary<4>::max_slack)
      .def_readonly("step_norm", &RtiSummary<4>::step_norm)
      .def_readonly("timing", &RtiSummary<4>::timing);

  py::class_<Nmpc, Controller>(m, "NmpcController",
                               "The paper's NMPC of a scenario (what fly() flies by default), step by step")
      .def(py::init([](const Scenario& s) {
             s.validate();
             return std::make_unique<Nmpc>(make_scenario_ocp(s), s);
           }),
           "scenario"_a)
      .def("observe", &observe, "obs"_a,
           "The observation's goal (if new_goal), target and detections into the problem, for the next prepare()")
      .def(
          "reset",
          [](Nmpc& c, const PyObservation& o) {
            observe(c, o);
            c.solver().reset(o.state);
          },
          "obs"_a, "observe(obs), then the trajectory reset to hover at obs.state")
      .def(
          "prepare", [](Nmpc& c) { rti_of(c).prepare(); }, "The preparation phase: shift, linearise, condense")
      .def(
          "feedback",
          [](Nmpc& c, const py::object& x) {
            const RtiSummary<4> s = rti_of(c).feedback(state_of(x, "x"));
            return py::make_tuple(Input(s.command), s);
          },
          "x"_a, "The feedback phase for the measured state (9): (command (4), SolverSummary)")
      .def_property_readonly("states",
                             [](Nmpc& c) {
                               const auto& xs = c.solver().states();
                               Eigen::MatrixXd a(static_cast<Eigen::Index>(xs.size()), 9);
                               for (std::size_t k = 0; k < xs.size(); ++k)
                                 a.row(static_cast<Eigen::Index>(k)) = xs[k].transpose();
                               return a;
                             })
      .def_property_readonly("inputs", [](Nmpc& c) {
        const auto& us = c.solver().inputs();
        Eigen::MatrixXd a(static_cast<Eigen::Index>(us.size()), 4);
        for (std::size_t k = 0; k < us.size(); ++k) a.row(static_cast<Eigen::Index>(k)) = us[k].transpose();
        return a;
      });
}
