// Scenario files: the only translation unit that includes yaml-cpp. Every key is checked
// against a closed list, every value against its type, then Scenario::validate() checks the
// ranges; any failure throws ScenarioError "<file>:<line>: <key>: expected ..., got ...".
#include <algorithm>
#include <cctype>
#include <fstream>
#include <initializer_list>
#include <sstream>
#include <string>
#include <string_view>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "sightline/sim/scenario.hpp"

namespace sightline {
namespace {

std::string join(const std::string& path, std::string_view name) {
  return path.empty() ? std::string(name) : fmt::format("{}.{}", path, name);
}

std::string describe(const YAML::Node& n) {
  if (!n.IsDefined() || n.IsNull()) return "nothing (null)";
  if (n.IsScalar()) return fmt::format("'{}'", n.Scalar());
  if (n.IsSequence()) return fmt::format("a sequence of {}", n.size());
  if (n.IsMap()) return "a mapping";
  return "an unknown node";
}

class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void fail(const std::string& key, const YAML::Node& n, std::string_view expected) const {
    throw ScenarioError(file_, key, fmt::format("{}{}: {}: expected {}, got {}", file_, line(n), key, expected,
                                                describe(n)));
  }

  [[noreturn]] void missing(const std::string& key, const YAML::Node& parent, std::string_view expected) const {
    throw ScenarioError(file_, key, fmt::format("{}{}: {}: missing, expected {}", file_, line(parent), key, expected));
  }

  /// A mapping whose keys all belong to `allowed`.
  void mapping(const YAML::Node& n, const std::string& path, std::initializer_list<std::string_view> allowed) const {
    if (!n.IsMap()) fail(path.empty() ? "(top level)" : path, n, "a mapping");
    for (auto it = n.begin(); it != n.end(); ++it) {
      const auto& kv = *it;
      if (!kv.first.IsScalar()) fail(path, kv.first, "a plain key");
      const std::string k = kv.first.Scalar();
      // yaml-cpp keeps a repeated key's first value and drops the rest without a word.
      for (auto prev = n.begin(); prev != it; ++prev)
        if (prev->first.IsScalar() && prev->first.Scalar() == k)
          throw ScenarioError(file_, join(path, k),
                              fmt::format("{}{}: {}: repeated key (first at line {})", file_, line(kv.first),
                                          join(path, k), prev->first.Mark().line + 1));
      bool known = false;
      for (std::string_view a : allowed) known = known || a == k;
      if (!known) {
        std::string list;
        for (std::string_view a : allowed) list += fmt::format("{}{}", list.empty() ? "" : ", ", a);
        throw ScenarioError(file_, join(path, k),
                            fmt::format("{}{}: {}: unknown key (expected one of: {})", file_, line(kv.first),
                                        join(path, k), list));
      }
    }
  }

  double number(const YAML::Node& n, const std::string& key) const {
    double v = 0.0;
    if (!n.IsScalar() || !YAML::convert<double>::decode(n, v)) fail(key, n, "a number");
    return v;
  }
  int integer(const YAML::Node& n, const std::string& key) const {
    int v = 0;
    if (!n.IsScalar() || !YAML::convert<int>::decode(n, v)) fail(key, n, "an integer");
    return v;
  }
  std::uint64_t seed(const YAML::Node& n, const std::string& key) const {
    std::uint64_t v = 0;
    if (!n.IsScalar() || n.Scalar().empty() || n.Scalar().front() == '-' ||
        n.Scalar().find_first_not_of("0123456789") != std::string::npos ||
        !YAML::convert<std::uint64_t>::decode(n, v))
      fail(key, n, "a non-negative integer");
    return v;
  }
  bool boolean(const YAML::Node& n, const std::string& key) const {
    bool v = false;
    if (!n.IsScalar() || !YAML::convert<bool>::decode(n, v)) fail(key, n, "true or false");
    return v;
  }
  /// One of `options`, by its to_string() name; the error lists them.
  template <class E>
  E choice(const YAML::Node& n, const std::string& key, std::initializer_list<E> options) const {
    const std::string v = n.IsScalar() ? n.Scalar() : std::string();
    std::string names;
    for (E e : options) {
      if (v == to_string(e)) return e;
      names += fmt::format("{}{}", names.empty() ? "" : ", ", to_string(e));
    }
    fail(key, n, fmt::format("one of {}", names));
  }
  std::string text(const YAML::Node& n, const std::string& key) const {
    if (!n.IsScalar()) fail(key, n, "a string");
    return n.Scalar();
  }
  template <int N>
  Vector<N> vec(const YAML::Node& n, const std::string& key) const {
    if (!n.IsSequence() || n.size() != N) fail(key, n, fmt::format("a sequence of {} numbers", N));
    Vector<N> v;
    for (int i = 0; i < N; ++i) v[i] = number(n[static_cast<std::size_t>(i)], fmt::format("{}[{}]", key, i));
    return v;
  }

  /// Calls f(node, key) when `name` is present in `map`.
  template <class F>
  void opt(const YAML::Node& map, std::string_view name, const std::string& path, F&& f) const {
    const YAML::Node n = map[std::string(name)];
    if (n.IsDefined()) f(n, join(path, name));
  }

  const std::string& file() const noexcept { return file_; }

 private:
  static std::string line(const YAML::Node& n) {
    if (!n.IsDefined()) return {};
    const YAML::Mark m = n.Mark();
    return m.line >= 0 ? fmt::format(":{}", m.line + 1) : std::string();
  }
  std::string file_;
};

void read_vehicle(const Reader& r, const YAML::Node& n, VehicleSettings& v) {
  const std::string p = "vehicle";
  r.mapping(n, p,
            {"mass", "inertia", "arm_length", "rotor0_angle", "thrust_constant", "moment_constant", "max_rotor_speed",
             "motor_time_constant_up", "motor_time_constant_down", "collision_body", "body_radius", "start", "start_yaw",
             "attitude"});
  MultirotorParams& m = v.params;
  r.opt(n, "mass", p, [&](const auto& x, const auto& k) { m.mass = r.number(x, k); });
  r.opt(n, "inertia", p, [&](const auto& x, const auto& k) { m.inertia = r.vec<3>(x, k); });
  r.opt(n, "arm_length", p, [&](const auto& x, const auto& k) { m.arm_length = r.number(x, k); });
  r.opt(n, "rotor0_angle", p, [&](const auto& x, const auto& k) { m.rotor0_angle = r.number(x, k); });
  r.opt(n, "thrust_constant", p, [&](const auto& x, const auto& k) { m.thrust_constant = r.number(x, k); });
  r.opt(n, "moment_constant", p, [&](const auto& x, const auto& k) { m.moment_constant = r.number(x, k); });
  r.opt(n, "max_rotor_speed", p, [&](const auto& x, const auto& k) { m.max_rotor_speed = r.number(x, k); });
  r.opt(n, "motor_time_constant_up", p,
        [&](const auto& x, const auto& k) { m.motor_time_constant_up = r.number(x, k); });
  r.opt(n, "motor_time_constant_down", p,
        [&](const auto& x, const auto& k) { m.motor_time_constant_down = r.number(x, k); });
  r.opt(n, "collision_body", p,
        [&](const auto& x, const auto& k) { v.collision_body = r.choice(x, k, {BodyShape::firefly, BodyShape::sphere}); });
  r.opt(n, "body_radius", p, [&](const auto& x, const auto& k) { v.body_radius = r.number(x, k); });
  r.opt(n, "start", p, [&](const auto& x, const auto& k) { v.start = r.vec<3>(x, k); });
  r.opt(n, "start_yaw", p, [&](const auto& x, const auto& k) { v.start_yaw = r.number(x, k); });
  r.opt(n, "attitude", p, [&](const YAML::Node& a, const std::string& pa) {
    r.mapping(a, pa, {"command_gain", "roll_pitch_kp", "roll_pitch_kd", "yaw_rate_kp"});
    AttitudeControllerParams& c = v.attitude;
    r.opt(a, "command_gain", pa, [&](const auto& x, const auto& k) { c.command_gain = r.number(x, k); });
    r.opt(a, "roll_pitch_kp", pa, [&](const auto& x, const auto& k) { c.roll_pitch_kp = r.number(x, k); });
    r.opt(a, "roll_pitch_kd", pa, [&](const auto& x, const auto& k) { c.roll_pitch_kd = r.number(x, k); });
    r.opt(a, "yaw_rate_kp", pa, [&](const auto& x, const auto& k) { c.yaw_rate_kp = r.number(x, k); });
  });
}

void read_camera(const Reader& r, const YAML::Node& n, CameraSettings& c) {
  const std::string p = "camera";
  r.mapping(n, p, {"fx", "fy", "cols", "rows", "cx", "cy", "p_BC", "pitch"});
  r.opt(n, "fx", p, [&](const auto& x, const auto& k) { c.fx = r.number(x, k); });
  r.opt(n, "fy", p, [&](const auto& x, const auto& k) { c.fy = r.number(x, k); });
  r.opt(n, "cols", p, [&](const auto& x, const auto& k) { c.cols = r.number(x, k); });
  r.opt(n, "rows", p, [&](const auto& x, const auto& k) { c.rows = r.number(x, k); });
  r.opt(n, "cx", p, [&](const auto& x, const auto& k) { c.cx = r.number(x, k); });
  r.opt(n, "cy", p, [&](const auto& x, const auto& k) { c.cy = r.number(x, k); });
  r.opt(n, "p_BC", p, [&](const auto& x, const auto& k) { c.p_BC = r.vec<3>(x, k); });
  r.opt(n, "pitch", p, [&](const auto& x, const auto& k) { c.pitch = r.number(x, k); });
}

void read_obstacles(const Reader& r, const YAML::Node& n, std::vector<BoxObstacle>& out) {
  if (!n.IsSequence() && !n.IsNull()) r.fail("obstacles", n, "a sequence of {name, center, size} boxes");
  std::vector<BoxObstacle> boxes;
  if (n.IsSequence()) {
    for (std::size_t i = 0; i < n.size(); ++i) {
      const std::string p = fmt::format("obstacles[{}]", i);
      const YAML::Node b = n[i];
      r.mapping(b, p, {"name", "center", "size"});
      if (!b["center"].IsDefined()) r.missing(join(p, "center"), b, "a sequence of 3 numbers");
      if (!b["size"].IsDefined()) r.missing(join(p, "size"), b, "a sequence of 3 numbers");
      BoxObstacle box;
      box.name = fmt::format("box{}", i);
      r.opt(b, "name", p, [&](const auto& x, const auto& k) { box.name = r.text(x, k); });
      box.center = r.vec<3>(b["center"], join(p, "center"));
      box.size = r.vec<3>(b["size"], join(p, "size"));
      boxes.push_back(box);
    }
  }
  out = boxes;
}

void read_scene(const Reader& r, const YAML::Node& n, SceneSettings& c) {
  const std::string p = "scene";
  r.mapping(n, p,
            {"sampler", "poles", "bars", "boxes", "pole_width", "pole_height", "bar_thickness", "bar_length",
             "box_size", "target_margin", "min_gap", "min_free_fraction"});
  r.opt(n, "sampler", p, [&](const auto& x, const auto& k) {
    c.sampler = r.choice(x, k, {SceneSampler::fixed, SceneSampler::random});
  });
  r.opt(n, "poles", p, [&](const auto& x, const auto& k) { c.poles = r.integer(x, k); });
  r.opt(n, "bars", p, [&](const auto& x, const auto& k) { c.bars = r.integer(x, k); });
  r.opt(n, "boxes", p, [&](const auto& x, const auto& k) { c.boxes = r.integer(x, k); });
  r.opt(n, "pole_width", p, [&](const auto& x, const auto& k) { c.pole_width = r.vec<2>(x, k); });
  r.opt(n, "pole_height", p, [&](const auto& x, const auto& k) { c.pole_height = r.vec<2>(x, k); });
  r.opt(n, "bar_thickness", p, [&](const auto& x, const auto& k) { c.bar_thickness = r.vec<2>(x, k); });
  r.opt(n, "bar_length", p, [&](const auto& x, const auto& k) { c.bar_length = r.vec<2>(x, k); });
  r.opt(n, "box_size", p, [&](const auto& x, const auto& k) { c.box_size = r.vec<2>(x, k); });
  r.opt(n, "target_margin", p, [&](const auto& x, const auto& k) { c.target_margin = r.number(x, k); });
  r.opt(n, "min_gap", p, [&](const auto& x, const auto& k) { c.min_gap = r.number(x, k); });
  r.opt(n, "min_free_fraction", p, [&](const auto& x, const auto& k) { c.min_free_fraction = r.number(x, k); });
}

void read_goals(const Reader& r, const YAML::Node& n, GoalSettings& g) {
  const std::string p = "goals";
  r.mapping(n, p,
            {"list", "count", "x_range", "y_range", "obstacle_margin", "start_at_random_goal", "period",
             "reach_tolerance"});
  r.opt(n, "list", p, [&](const YAML::Node& l, const std::string& k) {
    if (!l.IsSequence() && !l.IsNull()) r.fail(k, l, "a sequence of [x, y] goals");
    std::vector<Vector2> list;
    if (l.IsSequence())
      for (std::size_t i = 0; i < l.size(); ++i) list.push_back(r.vec<2>(l[i], fmt::format("{}[{}]", k, i)));
    g.list = list;
  });
  r.opt(n, "count", p, [&](const auto& x, const auto& k) { g.count = r.integer(x, k); });
  r.opt(n, "x_range", p, [&](const auto& x, const auto& k) {
    const Vector2 v = r.vec<2>(x, k);
    g.x_min = v[0];
    g.x_max = v[1];
  });
  r.opt(n, "y_range", p, [&](const auto& x, const auto& k) {
    const Vector2 v = r.vec<2>(x, k);
    g.y_min = v[0];
    g.y_max = v[1];
  });
  r.opt(n, "obstacle_margin", p, [&](const auto& x, const auto& k) { g.obstacle_margin = r.number(x, k); });
  r.opt(n, "start_at_random_goal", p,
        [&](const auto& x, const auto& k) { g.start_at_random_goal = r.boolean(x, k); });
  r.opt(n, "period", p, [&](const auto& x, const auto& k) { g.period = r.number(x, k); });
  r.opt(n, "reach_tolerance", p, [&](const auto& x, const auto& k) { g.reach_tolerance = r.number(x, k); });
}

void read_dynamic(const Reader& r, const YAML::Node& n, DynamicObstacleSettings& d) {
  const std::string p = "dynamic_obstacle";
  r.mapping(n, p,
            {"enabled", "delay", "speed", "direction", "size", "lead_time", "jump_fraction", "placement",
             "min_appear_distance", "jitter", "min_goal_jump", "weight"});
  r.opt(n, "enabled", p, [&](const auto& x, const auto& k) { d.enabled = r.boolean(x, k); });
  r.opt(n, "delay", p, [&](const auto& x, const auto& k) { d.delay = r.number(x, k); });
  r.opt(n, "speed", p, [&](const auto& x, const auto& k) { d.speed = r.number(x, k); });
  r.opt(n, "direction", p, [&](const auto& x, const auto& k) {
    d.direction = r.choice(x, k, {DirectionRule::sphere, DirectionRule::per_axis, DirectionRule::towards_vehicle});
  });
  r.opt(n, "size", p, [&](const auto& x, const auto& k) { d.size = r.number(x, k); });
  r.opt(n, "lead_time", p, [&](const auto& x, const auto& k) { d.lead_time = r.number(x, k); });
  r.opt(n, "jump_fraction", p, [&](const auto& x, const auto& k) { d.jump_fraction = r.number(x, k); });
  r.opt(n, "placement", p, [&](const auto& x, const auto& k) {
    d.placement = r.choice(x, k, {SpawnPlacement::at_goal, SpawnPlacement::at_appearance});
  });
  r.opt(n, "min_appear_distance", p,
        [&](const auto& x, const auto& k) { d.min_appear_distance = r.number(x, k); });
  r.opt(n, "jitter", p, [&](const auto& x, const auto& k) { d.jitter = r.number(x, k); });
  r.opt(n, "min_goal_jump", p, [&](const auto& x, const auto& k) { d.min_goal_jump = r.number(x, k); });
  r.opt(n, "weight", p, [&](const auto& x, const auto& k) { d.weight = r.number(x, k); });
}

void read_noise(const Reader& r, const YAML::Node& n, NoiseSettings& s) {
  const std::string p = "noise";
  r.mapping(n, p, {"position", "velocity", "attitude", "obstacle"});
  r.opt(n, "position", p, [&](const auto& x, const auto& k) { s.position = r.number(x, k); });
  r.opt(n, "velocity", p, [&](const auto& x, const auto& k) { s.velocity = r.number(x, k); });
  r.opt(n, "attitude", p, [&](const auto& x, const auto& k) { s.attitude = r.number(x, k); });
  r.opt(n, "obstacle", p, [&](const auto& x, const auto& k) { s.obstacle = r.number(x, k); });
}

void read_controller(const Reader& r, const YAML::Node& n, ControllerTuning& c) {
  const std::string p = "controller";
  r.mapping(n, p,
            {"horizon", "dt", "control_period", "iterations_per_step", "compute_delay", "delay_compensation", "q_stage", "q_terminal", "r_input",
             "perception_h", "perception_h_terminal", "u_lb", "u_ub", "obstacle_mode", "obstacle_penalty",
             "obstacle_sweep", "speed_margin", "avoidance_shape", "d_min", "static_weight", "shaping", "solver",
             "attitude_model", "emergency"});
  r.opt(n, "horizon", p, [&](const auto& x, const auto& k) { c.horizon = r.integer(x, k); });
  r.opt(n, "dt", p, [&](const auto& x, const auto& k) { c.dt = r.number(x, k); });
  r.opt(n, "control_period", p, [&](const auto& x, const auto& k) { c.control_period = r.number(x, k); });
  r.opt(n, "iterations_per_step", p, [&](const auto& x, const auto& k) { c.iterations_per_step = r.integer(x, k); });
  r.opt(n, "compute_delay", p, [&](const auto& x, const auto& k) { c.compute_delay = r.number(x, k); });
  r.opt(n, "delay_compensation", p,
        [&](const auto& x, const auto& k) { c.delay_compensation = r.boolean(x, k); });
  r.opt(n, "q_stage", p, [&](const auto& x, const auto& k) { c.q_stage = r.vec<9>(x, k); });
  r.opt(n, "q_terminal", p, [&](const auto& x, const auto& k) { c.q_terminal = r.vec<9>(x, k); });
  r.opt(n, "r_input", p, [&](const auto& x, const auto& k) { c.r_input = r.vec<4>(x, k); });
  r.opt(n, "perception_h", p, [&](const auto& x, const auto& k) { c.perception_h = r.number(x, k); });
  r.opt(n, "perception_h_terminal", p,
        [&](const auto& x, const auto& k) { c.perception_h_terminal = r.number(x, k); });
  r.opt(n, "u_lb", p, [&](const auto& x, const auto& k) { c.u_lb = r.vec<4>(x, k); });
  r.opt(n, "u_ub", p, [&](const auto& x, const auto& k) { c.u_ub = r.vec<4>(x, k); });
  r.opt(n, "obstacle_mode", p, [&](const auto& x, const auto& k) {
    c.obstacle_mode = r.choice(x, k, {ConstraintMode::off, ConstraintMode::hard, ConstraintMode::soft});
  });
  r.opt(n, "obstacle_penalty", p, [&](const YAML::Node& x, const std::string& k) {
    r.mapping(x, k, {"l1", "l2"});
    r.opt(x, "l1", k, [&](const auto& y, const auto& kk) { c.obstacle_penalty.l1 = r.number(y, kk); });
    r.opt(x, "l2", k, [&](const auto& y, const auto& kk) { c.obstacle_penalty.l2 = r.number(y, kk); });
  });
  r.opt(n, "obstacle_sweep", p, [&](const auto& x, const auto& k) { c.obstacle_sweep = r.boolean(x, k); });
  r.opt(n, "speed_margin", p, [&](const auto& x, const auto& k) { c.speed_margin = r.number(x, k); });
  r.opt(n, "avoidance_shape", p, [&](const auto& x, const auto& k) {
    c.avoidance_shape = r.choice(x, k, {AvoidanceShape::inverse, AvoidanceShape::inverse_squared});
  });
  r.opt(n, "d_min", p, [&](const auto& x, const auto& k) { c.d_min = r.number(x, k); });
  r.opt(n, "static_weight", p, [&](const auto& x, const auto& k) { c.static_weight = r.number(x, k); });
  r.opt(n, "shaping", p, [&](const YAML::Node& x, const std::string& k) {
    r.mapping(x, k, {"box_scale", "body_radius", "body_aspect", "uncertainty_gain", "velocity_time"});
    EllipsoidShaping& s = c.shaping;
    r.opt(x, "box_scale", k, [&](const auto& y, const auto& kk) { s.box_scale = r.number(y, kk); });
    r.opt(x, "body_radius", k, [&](const auto& y, const auto& kk) { s.body_radius = r.number(y, kk); });
    r.opt(x, "body_aspect", k, [&](const auto& y, const auto& kk) { s.body_aspect = r.number(y, kk); });
    r.opt(x, "uncertainty_gain", k, [&](const auto& y, const auto& kk) { s.uncertainty_gain = r.number(y, kk); });
    r.opt(x, "velocity_time", k, [&](const auto& y, const auto& kk) { s.velocity_time = r.number(y, kk); });
  });
  r.opt(n, "attitude_model", p, [&](const YAML::Node& x, const std::string& k) {
    r.mapping(x, k, {"tau_roll", "tau_pitch", "k_roll", "k_pitch"});
    AttitudeModelTuning& a = c.attitude_model;
    r.opt(x, "tau_roll", k, [&](const auto& y, const auto& kk) { a.tau_roll = r.number(y, kk); });
    r.opt(x, "tau_pitch", k, [&](const auto& y, const auto& kk) { a.tau_pitch = r.number(y, kk); });
    r.opt(x, "k_roll", k, [&](const auto& y, const auto& kk) { a.k_roll = r.number(y, kk); });
    r.opt(x, "k_pitch", k, [&](const auto& y, const auto& kk) { a.k_pitch = r.number(y, kk); });
  });
  r.opt(n, "solver", p, [&](const YAML::Node& x, const std::string& k) {
    r.mapping(x, k,
              {"tolerance", "hessian", "time_budget_us", "ipopt_fallback", "ipopt_fallback_budget_s", "state_limit",
               "qp_factorization", "qp_method"});
    SolverTuning& t = c.solver;
    r.opt(x, "tolerance", k, [&](const auto& y, const auto& kk) { t.tolerance = r.number(y, kk); });
    r.opt(x, "hessian", k, [&](const auto& y, const auto& kk) {
      t.hessian = r.choice(y, kk, {HessianModel::exact, HessianModel::gauss_newton});
    });
    r.opt(x, "time_budget_us", k, [&](const auto& y, const auto& kk) { t.time_budget_us = r.number(y, kk); });
    r.opt(x, "ipopt_fallback", k, [&](const auto& y, const auto& kk) { t.ipopt_fallback = r.boolean(y, kk); });
    r.opt(x, "ipopt_fallback_budget_s", k,
          [&](const auto& y, const auto& kk) { t.ipopt_fallback_budget_s = r.number(y, kk); });
    r.opt(x, "state_limit", k, [&](const auto& y, const auto& kk) { t.state_limit = r.number(y, kk); });
    r.opt(x, "qp_factorization", k, [&](const auto& y, const auto& kk) {
      t.qp_factorization = r.choice(y, kk, {QpFactorization::riccati, QpFactorization::dense});
    });
    r.opt(x, "qp_method", k, [&](const auto& y, const auto& kk) {
      t.qp_method = r.choice(y, kk, {QpMethod::automatic, QpMethod::condensed, QpMethod::stagewise});
    });
  });
  r.opt(n, "emergency", p, [&](const YAML::Node& x, const std::string& k) {
    r.mapping(x, k,
              {"enabled", "guesses", "max_iterations", "on_margin", "offset", "brake_time", "feasibility_tolerance",
               "time_budget_us"});
    EmergencySettings& e = c.emergency;
    r.opt(x, "enabled", k, [&](const auto& y, const auto& kk) { e.enabled = r.boolean(y, kk); });
    r.opt(x, "guesses", k, [&](const auto& y, const auto& kk) { e.guesses = r.integer(y, kk); });
    r.opt(x, "max_iterations", k, [&](const auto& y, const auto& kk) { e.max_iterations = r.integer(y, kk); });
    r.opt(x, "on_margin", k, [&](const auto& y, const auto& kk) { e.on_margin = r.boolean(y, kk); });
    r.opt(x, "offset", k, [&](const auto& y, const auto& kk) { e.offset = r.number(y, kk); });
    r.opt(x, "brake_time", k, [&](const auto& y, const auto& kk) { e.brake_time = r.number(y, kk); });
    r.opt(x, "feasibility_tolerance", k,
          [&](const auto& y, const auto& kk) { e.feasibility_tolerance = r.number(y, kk); });
    r.opt(x, "time_budget_us", k, [&](const auto& y, const auto& kk) { e.time_budget_us = r.number(y, kk); });
  });
}

void read_durations(const Reader& r, const YAML::Node& n, DurationSettings& d) {
  const std::string p = "durations";
  r.mapping(n, p, {"plant_dt", "planning_window", "emergency_window"});
  r.opt(n, "plant_dt", p, [&](const auto& x, const auto& k) { d.plant_dt = r.number(x, k); });
  r.opt(n, "planning_window", p, [&](const auto& x, const auto& k) { d.planning_window = r.number(x, k); });
  r.opt(n, "emergency_window", p, [&](const auto& x, const auto& k) { d.emergency_window = r.number(x, k); });
}

Scenario read(const Reader& r, const YAML::Node& root) {
  Scenario s = default_scenario();
  r.mapping(root, "",
            {"name", "seed", "vehicle", "camera", "target", "volume", "scene", "obstacles", "goals", "dynamic_obstacle",
             "noise", "controller", "durations"});
  r.opt(root, "name", "", [&](const auto& x, const auto& k) { s.name = r.text(x, k); });
  r.opt(root, "seed", "", [&](const auto& x, const auto& k) { s.seed = r.seed(x, k); });
  r.opt(root, "vehicle", "", [&](const auto& x, const auto&) { read_vehicle(r, x, s.vehicle); });
  r.opt(root, "camera", "", [&](const auto& x, const auto&) { read_camera(r, x, s.camera); });
  r.opt(root, "target", "", [&](const YAML::Node& x, const std::string& k) {
    r.mapping(x, k, {"position", "size"});
    r.opt(x, "position", k, [&](const auto& y, const auto& kk) { s.target.position = r.vec<3>(y, kk); });
    r.opt(x, "size", k, [&](const auto& y, const auto& kk) { s.target.size = r.number(y, kk); });
  });
  r.opt(root, "volume", "", [&](const YAML::Node& x, const std::string& k) {
    r.mapping(x, k, {"min", "max"});
    r.opt(x, "min", k, [&](const auto& y, const auto& kk) { s.volume.min = r.vec<3>(y, kk); });
    r.opt(x, "max", k, [&](const auto& y, const auto& kk) { s.volume.max = r.vec<3>(y, kk); });
  });
  r.opt(root, "scene", "", [&](const auto& x, const auto&) { read_scene(r, x, s.scene); });
  r.opt(root, "obstacles", "", [&](const auto& x, const auto&) { read_obstacles(r, x, s.obstacles); });
  r.opt(root, "goals", "", [&](const auto& x, const auto&) { read_goals(r, x, s.goals); });
  r.opt(root, "dynamic_obstacle", "", [&](const auto& x, const auto&) { read_dynamic(r, x, s.dynamic_obstacle); });
  r.opt(root, "noise", "", [&](const auto& x, const auto&) { read_noise(r, x, s.noise); });
  r.opt(root, "controller", "", [&](const auto& x, const auto&) { read_controller(r, x, s.controller); });
  r.opt(root, "durations", "", [&](const auto& x, const auto&) { read_durations(r, x, s.durations); });
  try {
    s.validate();
  } catch (const InvalidArgument& e) {
    throw ScenarioError(r.file(), e.field(), fmt::format("{}: {}", r.file(), e.what()));
  }
  return s;
}

template <int N>
std::string seq(const Vector<N>& v) {
  std::string out = "[";
  for (int i = 0; i < N; ++i) out += fmt::format("{}{}", i ? ", " : "", v[i]);
  return out + "]";
}

// A string as a YAML scalar that reads back as the same string: plain when that is safe, else
// double-quoted with escapes ('#' too: align_comments looks for " #"). Found by fuzz_scenario.
std::string scalar(const std::string& v) {
  const auto safe = [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-' || c == '+';
  };
  const bool plain = !v.empty() && (std::isalnum(static_cast<unsigned char>(v[0])) || v[0] == '_') &&
                     std::all_of(v.begin(), v.end(), safe) && v != "null" && v != "Null" && v != "NULL";
  if (plain) return v;
  std::string out = "\"";
  for (const char c : v) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') out += fmt::format("\\{}", c);
    else if (c == '#' || u < 0x20 || u == 0x7f) out += fmt::format("\\x{:02X}", u);
    else out += c;
  }
  return out + '"';
}

// Trailing comments start in one column (the values before them never contain '#').
std::string align_comments(const std::string& text) {
  std::string out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) {
    const std::size_t hash = l.find(" #");
    if (l.empty() || l.front() == '#' || hash == std::string::npos) {
      out += l + '\n';
      continue;
    }
    std::string head = l.substr(0, hash);
    head.erase(head.find_last_not_of(' ') + 1);
    out += fmt::format("{:<{}}{}\n", head, std::max<std::size_t>(33, head.size() + 2), l.substr(l.find('#', hash)));
  }
  return out;
}

}  // namespace

Scenario parse_scenario(const std::string& yaml, const std::string& origin) {
  const Reader r(origin);
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    throw ScenarioError(origin, "", fmt::format("{}:{}: not valid YAML: {}", origin, e.mark.line + 1, e.msg));
  }
  return read(r, root);
}

Scenario load_scenario(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ScenarioError(path, "", fmt::format("{}: cannot open the scenario file", path));
  std::ostringstream text;
  text << in.rdbuf();
  return parse_scenario(text.str(), path);
}

std::string to_yaml(const Scenario& s) {
  std::string o;
  auto line = [&o](std::string_view l) {
    o += l;
    o += '\n';
  };
  const MultirotorParams& m = s.vehicle.params;
  const AttitudeControllerParams& a = s.vehicle.attitude;
  line("# Sightline scenario (docs/experiments.md). Keys left out keep the built-in defaults.");
  line(fmt::format("name: {}", scalar(s.name)));
  line(fmt::format("seed: {}                          # base seed of goals, spawns and noise", s.seed));
  line("vehicle:                         # the plant: RotorS firefly hexarotor");
  line(fmt::format("  mass: {}                   # [kg]", m.mass));
  line(fmt::format("  inertia: {}  # [kg m^2] about body x, y, z", seq<3>(m.inertia)));
  line(fmt::format("  arm_length: {}              # [m]", m.arm_length));
  line(fmt::format("  rotor0_angle: {}   # [rad] azimuth of rotor 0", m.rotor0_angle));
  line(fmt::format("  thrust_constant: {}    # [N/(rad/s)^2]", m.thrust_constant));
  line(fmt::format("  moment_constant: {}        # [m]", m.moment_constant));
  line(fmt::format("  max_rotor_speed: {}         # [rad/s]", m.max_rotor_speed));
  line(fmt::format("  motor_time_constant_up: {}  # [s]", m.motor_time_constant_up));
  line(fmt::format("  motor_time_constant_down: {} # [s]", m.motor_time_constant_down));
  line(fmt::format("  collision_body: {}       # failure test: firefly (the RotorS model) or sphere",
                   to_string(s.vehicle.collision_body)));
  line(fmt::format("  body_radius: {}            # [m] collision sphere", s.vehicle.body_radius));
  line(fmt::format("  start: {}            # [m] hover start", seq<3>(s.vehicle.start)));
  line(fmt::format("  start_yaw: {}                 # [rad]", s.vehicle.start_yaw));
  line("  attitude:                      # low-level PD attitude controller");
  line(fmt::format("    command_gain: {}            # [-]", a.command_gain));
  line(fmt::format("    roll_pitch_kp: {}           # [1/s^2]", a.roll_pitch_kp));
  line(fmt::format("    roll_pitch_kd: {}            # [1/s]", a.roll_pitch_kd));
  line(fmt::format("    yaw_rate_kp: {}              # [1/s]", a.yaw_rate_kp));
  const CameraSettings& c = s.camera;
  line("camera:");
  line(fmt::format("  fx: {}                      # [px]", c.fx));
  line(fmt::format("  fy: {}                      # [px]", c.fy));
  line(fmt::format("  cols: {}                      # [px]", c.cols));
  line(fmt::format("  rows: {}                      # [px]", c.rows));
  line(fmt::format("  cx: {}                      # [px]", c.cx));
  line(fmt::format("  cy: {}                      # [px]", c.cy));
  line(fmt::format("  p_BC: {}       # [m] camera in the body frame", seq<3>(c.p_BC)));
  line(fmt::format("  pitch: {}                     # [rad] downward pitch", c.pitch));
  line("target:");
  line(fmt::format("  position: {}            # [m]", seq<3>(s.target.position)));
  line(fmt::format("  size: {}                      # [m]", s.target.size));
  line("volume:                          # the start and every goal lie inside");
  line(fmt::format("  min: {}          # [m]", seq<3>(s.volume.min)));
  line(fmt::format("  max: {}             # [m]", seq<3>(s.volume.max)));
  const SceneSettings& sc = s.scene;
  line("scene:                           # where the boxes come from");
  line(fmt::format("  sampler: {}                 # fixed: the obstacles list; random: drawn per flight from its seed",
                   to_string(sc.sampler)));
  line(fmt::format("  poles: {}                       # random: poles standing on the ground", sc.poles));
  line(fmt::format("  bars: {}                        # random: horizontal bars along x or y", sc.bars));
  line(fmt::format("  boxes: {}                       # random: boxes", sc.boxes));
  line(fmt::format("  pole_width: {}           # [m] [min, max]", seq<2>(sc.pole_width)));
  line(fmt::format("  pole_height: {}          # [m] [min, max]", seq<2>(sc.pole_height)));
  line(fmt::format("  bar_thickness: {}        # [m] [min, max]", seq<2>(sc.bar_thickness)));
  line(fmt::format("  bar_length: {}           # [m] [min, max]", seq<2>(sc.bar_length)));
  line(fmt::format("  box_size: {}             # [m] [min, max] of each edge", seq<2>(sc.box_size)));
  line(fmt::format("  target_margin: {}             # [m] boxes at least this far from the target", sc.target_margin));
  line(fmt::format("  min_gap: {}                   # [m] between boxes; 0: no overlap", sc.min_gap));
  line(fmt::format("  min_free_fraction: {}      # [-] of the goal ranges clear by goals.obstacle_margin",
                   sc.min_free_fraction));
  line(s.obstacles.empty() ? "obstacles: []" : "obstacles:                       # boxes: centre and full extents [m]");
  for (const BoxObstacle& b : s.obstacles)
    line(fmt::format("  - {{name: {}, center: {}, size: {}}}", scalar(b.name), seq<3>(b.center), seq<3>(b.size)));
  const GoalSettings& g = s.goals;
  line("goals:                           # height and yaw of every goal face the target");
  if (g.list.empty()) {
    line("  list: []                       # [m] (x, y) goals; empty: random sampler");
  } else {
    line("  list:                          # [m] (x, y) goals");
    for (const Vector2& xy : g.list) line(fmt::format("    - {}", seq<2>(xy)));
  }
  line(fmt::format("  count: {}                       # random goals per flight", g.count));
  line(fmt::format("  x_range: [{}, {}]               # [m]", g.x_min, g.x_max));
  line(fmt::format("  y_range: [{}, {}]               # [m]", g.y_min, g.y_max));
  line(fmt::format("  obstacle_margin: {}           # [m] samples nearer a box are redrawn", g.obstacle_margin));
  line(fmt::format("  start_at_random_goal: {}    # hover-to-hover from one more sampled goal",
                   g.start_at_random_goal));
  line(fmt::format("  period: {}                     # [s] per goal", g.period));
  line(fmt::format("  reach_tolerance: {}           # [m]", g.reach_tolerance));
  const DynamicObstacleSettings& d = s.dynamic_obstacle;
  line("dynamic_obstacle:                # a cube on the planned path, placed at each new goal, shown after delay");
  line(fmt::format("  enabled: {}", d.enabled));
  line(fmt::format("  delay: {}                     # [s] after the new goal", d.delay));
  line(fmt::format("  speed: {}                     # [m/s]", d.speed));
  line(fmt::format("  direction: {}              # sphere, per_axis or towards_vehicle", to_string(d.direction)));
  line(fmt::format("  size: {}                      # [m] cube edge", d.size));
  line(fmt::format("  lead_time: {}                   # [s] along the planned path", d.lead_time));
  line(fmt::format("  jump_fraction: {}  # [-] of the goal jump, towards the new goal", d.jump_fraction));
  line(fmt::format("  placement: {}            # at_goal or at_appearance: when the plan gives the spawn point",
                   to_string(d.placement)));
  line(fmt::format("  min_appear_distance: {}  # [m] cube surface to vehicle centre when it appears",
                   d.min_appear_distance));
  line(fmt::format("  jitter: {}                   # [m] per axis", d.jitter));
  line(fmt::format("  min_goal_jump: {}               # [m]", d.min_goal_jump));
  line(fmt::format("  weight: {}                     # avoidance-cost weight", d.weight));
  const NoiseSettings& n = s.noise;
  line("noise:                           # standard deviations");
  line(fmt::format("  position: {}                    # [m]", n.position));
  line(fmt::format("  velocity: {}                    # [m/s]", n.velocity));
  line(fmt::format("  attitude: {}                    # [rad]", n.attitude));
  line(fmt::format("  obstacle: {}                 # [m] detections", n.obstacle));
  const ControllerTuning& t = s.controller;
  line("controller:");
  line(fmt::format("  horizon: {}                    # N", t.horizon));
  line(fmt::format("  dt: {}                        # [s]", t.dt));
  line(fmt::format("  control_period: {}           # [s]", t.control_period));
  line(fmt::format("  iterations_per_step: {}         # 1: one RTI", t.iterations_per_step));
  line(fmt::format("  compute_delay: {}              # [s] measurement to command", t.compute_delay));
  line(fmt::format("  delay_compensation: {}     # predict the state over compute_delay", t.delay_compensation));
  line(fmt::format("  q_stage: {}", seq<9>(t.q_stage)));
  line(fmt::format("  q_terminal: {}", seq<9>(t.q_terminal)));
  line(fmt::format("  r_input: {}    # (t, roll, pitch, yaw rate)", seq<4>(t.r_input)));
  line(fmt::format("  perception_h: {}              # [1/px]", t.perception_h));
  line(fmt::format("  perception_h_terminal: {}  # [1/px]", t.perception_h_terminal));
  line(fmt::format("  u_lb: {}", seq<4>(t.u_lb)));
  line(fmt::format("  u_ub: {}", seq<4>(t.u_ub)));
  line(fmt::format("  obstacle_mode: {}               # off, hard or soft", to_string(t.obstacle_mode)));
  line(fmt::format("  obstacle_penalty: {{l1: {}, l2: {}}}", t.obstacle_penalty.l1, t.obstacle_penalty.l2));
  line(fmt::format("  obstacle_sweep: {}              # rows bound the closest approach between nodes",
                   t.obstacle_sweep));
  line(fmt::format("  speed_margin: {}                # [s] rows bound d'Wd this far ahead at its closing rate; 0 = off",
                   t.speed_margin));
  line(fmt::format("  avoidance_shape: {}       # inverse (w/q) or inverse_squared (w/q^2)",
                   to_string(t.avoidance_shape)));
  line(fmt::format("  d_min: {}                       # d'Wd >= d_min", t.d_min));
  line(fmt::format("  static_weight: {}               # avoidance-cost weight of each box", t.static_weight));
  line(fmt::format("  shaping: {{box_scale: {}, body_radius: {}, body_aspect: {}, uncertainty_gain: {}, velocity_time: {}}}",
                   t.shaping.box_scale, t.shaping.body_radius, t.shaping.body_aspect, t.shaping.uncertainty_gain,
                   t.shaping.velocity_time));
  line(fmt::format("  attitude_model: {{tau_roll: {}, tau_pitch: {}, k_roll: {}, k_pitch: {}}}  # [s], [-]",
                   t.attitude_model.tau_roll, t.attitude_model.tau_pitch, t.attitude_model.k_roll,
                   t.attitude_model.k_pitch));
  const SolverTuning& v = t.solver;
  line("  solver:");
  line(fmt::format("    tolerance: {}               # SQP: infeasibility and reduced gradient", v.tolerance));
  line(fmt::format("    hessian: {}                  # SQP: exact or gauss_newton", to_string(v.hessian)));
  line(fmt::format("    time_budget_us: {}             # [us] per control step; 0 = none", v.time_budget_us));
  line(fmt::format("    ipopt_fallback: {}         # Ipopt on the full NLP when a QP fails", v.ipopt_fallback));
  line(fmt::format("    ipopt_fallback_budget_s: {}  # [s] its CPU time", v.ipopt_fallback_budget_s));
  line(fmt::format("    state_limit: {}          # an estimate entry beyond it is invalid input", v.state_limit));
  line(fmt::format("    qp_factorization: {}       # riccati or dense (the condensed QP's)", to_string(v.qp_factorization)));
  line(fmt::format("    qp_method: {}            # automatic, condensed or stagewise", to_string(v.qp_method)));
  const EmergencySettings& e = t.emergency;
  line("  emergency:  # multi-start SQP re-solves when an obstacle appears or the plan is in its margin");
  line(fmt::format("    enabled: {}  # off: one RTI every step", e.enabled));
  line(fmt::format("    guesses: {}  # the first n of current, left, right, over, under, brake",
                   e.guesses));
  line(fmt::format("    max_iterations: {}  # SQP iterations per start", e.max_iterations));
  line(fmt::format("    on_margin: {}  # also when the plan is inside an obstacle's d_min", e.on_margin));
  line(fmt::format("    offset: {}  # [m] the bent starts' offset at the obstacle", e.offset));
  line(fmt::format("    brake_time: {}  # [s] the braking start's velocity time constant", e.brake_time));
  line(fmt::format("    feasibility_tolerance: {}  # slack, defect and row violation of a feasible result",
                   e.feasibility_tolerance));
  line(fmt::format("    time_budget_us: {}  # [us] wall-clock guard per step; 0 = none (deterministic)",
                   e.time_budget_us));
  line("durations:");
  line(fmt::format("  plant_dt: {}  # [s]", s.durations.plant_dt));
  line(fmt::format("  planning_window: {}  # [s]", s.durations.planning_window));
  line(fmt::format("  emergency_window: {}          # [s]", s.durations.emergency_window));
  return align_comments(o);
}

}  // namespace sightline
