// The flight replay page (sim/replay.hpp): the template src/sim/replay/replay.html with the
// flight as JSON, three.js and the page's script put in at its three markers. The three
// files are embedded at build time (cmake/embed_files.cmake -> replay_assets.cpp).
#include "sightline/sim/replay.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <iterator>
#include <limits>
#include <ostream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>

#include "sightline/core/error.hpp"

namespace sightline::detail {
extern const unsigned char kReplayTemplate[];
extern const std::size_t kReplayTemplate_size;
extern const unsigned char kReplayScript[];
extern const std::size_t kReplayScript_size;
extern const unsigned char kThreeJs[];
extern const std::size_t kThreeJs_size;
}  // namespace sightline::detail

namespace sightline {
namespace {

std::string_view asset(const unsigned char* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

/// A JSON number with `digits` after the point, or null when not finite (JSON has no inf).
void num(std::string& o, double v, int digits) {
  if (!std::isfinite(v)) {
    o += "null";
    return;
  }
  fmt::format_to(std::back_inserter(o), "{:.{}f}", v, digits);
}

void vec(std::string& o, const Vector3& v, int digits) {
  o += '[';
  for (int i = 0; i < 3; ++i) {
    if (i > 0) o += ',';
    num(o, v[i], digits);
  }
  o += ']';
}

/// A JSON string; `<` escaped too, so that no name can close the page's <script>.
void str(std::string& o, std::string_view s) {
  o += '"';
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += c;
    } else if (static_cast<unsigned char>(c) < 0x20 || c == '<') {
      fmt::format_to(std::back_inserter(o), "\\u{:04x}", static_cast<unsigned>(static_cast<unsigned char>(c)));
    } else {
      o += c;
    }
  }
  o += '"';
}

/// One per-step column: "name":[f(step 0),f(step 1),...].
template <class F>
void column(std::string& o, std::string_view name, const FlightLog& log, F&& f) {
  o += ",\n\"";
  o += name;
  o += "\":[";
  for (std::size_t k = 0; k < log.steps.size(); ++k) {
    if (k > 0) o += ',';
    f(log.steps[k], k);
  }
  o += ']';
}

std::string flight_json(const Scenario& s, const FlightLog& log, const FlightPlans& plans) {
  std::string o;
  o.reserve(log.steps.size() * (400 + 30 * static_cast<std::size_t>(plans.nodes)) + 4096);
  const EllipsoidShaping& shaping = s.controller.shaping;
  o += "{\"name\":";
  str(o, s.name);
  fmt::format_to(std::back_inserter(o), ",\"seed\":{},\"body\":{{\"shape\":", log.seed);
  str(o, to_string(log.body.shape));
  const FireflyGeometry& geo = log.body.firefly;
  o += ",\"radius\":";
  num(o, log.body.radius, 3);
  o += ",\"box\":";
  vec(o, geo.box_size, 4);
  fmt::format_to(std::back_inserter(o), ",\"rotors\":{},\"arm\":", geo.rotors);
  num(o, geo.arm_length, 4);
  o += ",\"rotor0\":";
  num(o, geo.rotor0_angle, 6);
  o += ",\"rotor_height\":";
  num(o, geo.rotor_height, 4);
  o += ",\"rotor_radius\":";
  num(o, geo.rotor_radius, 4);
  o += ",\"rotor_thickness\":";
  num(o, geo.rotor_thickness, 4);
  o += '}';
  o += ",\"failure\":";
  str(o, to_string(log.metrics.failure));
  o += ",\"failure_time\":";
  num(o, log.metrics.failure_time, 3);
  o += ",\"summary\":";
  str(o, flight_summary(log));
  const CameraSettings& c = s.camera;
  o += ",\n\"camera\":{\"cols\":";
  num(o, c.cols, 1);
  o += ",\"rows\":";
  num(o, c.rows, 1);
  o += ",\"cx\":";
  num(o, c.cx, 2);
  o += ",\"cy\":";
  num(o, c.cy, 2);
  o += "},\n\"target\":{\"p\":";
  vec(o, s.target.position, 3);
  o += ",\"size\":";
  num(o, s.target.size, 3);
  o += "},\n\"boxes\":[";
  // A random scene's boxes are the flight's own, drawn from its seed: the log holds them.
  const std::vector<BoxObstacle>& boxes = s.scene.sampler == SceneSampler::random ? log.obstacles : s.obstacles;
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    const BoxObstacle& b = boxes[i];
    const Obstacle det = static_detection(s, b, b.center);  // the ellipsoid the NMPC avoids
    o += i > 0 ? ",\n{\"name\":" : "\n{\"name\":";
    str(o, b.name);
    o += ",\"c\":";
    vec(o, b.center, 3);
    o += ",\"s\":";
    vec(o, b.size, 3);
    o += ",\"e\":";
    vec(o, shaping.semi_axes(det), 3);
    o += '}';
  }
  o += "],\n\"goals\":[";
  for (std::size_t i = 0; i < log.goals.size(); ++i) {
    const GoalRecord& g = log.goals[i];
    o += i > 0 ? ",{\"p\":" : "{\"p\":";
    vec(o, g.goal.position, 3);
    o += ",\"t\":";
    num(o, g.t_given, 3);
    o += '}';
  }
  o += "],\n\"spawns\":[";
  for (std::size_t i = 0; i < log.spawns.size(); ++i) {
    const SpawnRecord& sp = log.spawns[i];
    Obstacle det;
    det.size = Vector3::Constant(sp.size);
    det.velocity = sp.velocity;
    det.uncertainty = s.noise.obstacle;
    o += i > 0 ? ",{\"t\":" : "{\"t\":";
    num(o, sp.t, 3);
    o += ",\"size\":";
    num(o, sp.size, 3);
    o += ",\"e\":";
    vec(o, shaping.semi_axes(det), 3);
    o += '}';
  }
  o += "],\n\"steps\":{\"n\":";
  fmt::format_to(std::back_inserter(o), "{}", log.steps.size());
  column(o, "t", log, [&](const StepRecord& r, std::size_t) { num(o, r.t, 3); });
  column(o, "goal", log,
         [&](const StepRecord& r, std::size_t) { fmt::format_to(std::back_inserter(o), "{}", r.goal); });
  column(o, "phase", log, [&](const StepRecord& r, std::size_t) { str(o, to_string(r.phase)); });
  column(o, "status", log, [&](const StepRecord& r, std::size_t) { str(o, to_string(r.status)); });
  column(o, "source", log, [&](const StepRecord& r, std::size_t) { str(o, to_string(r.source)); });
  column(o, "p", log, [&](const StepRecord& r, std::size_t) { vec(o, r.position, 3); });
  column(o, "euler", log, [&](const StepRecord& r, std::size_t) { vec(o, r.euler, 4); });
  column(o, "pixel", log, [&](const StepRecord& r, std::size_t) {
    o += '[';
    num(o, r.pixel.x(), 2);
    o += ',';
    num(o, r.pixel.y(), 2);
    o += ']';
  });
  column(o, "depth", log, [&](const StepRecord& r, std::size_t) { num(o, r.target_depth, 3); });
  column(o, "pixel_error", log, [&](const StepRecord& r, std::size_t) { num(o, r.pixel.norm(), 3); });
  // The collision body's clearance from the nearest box or the cube [m], as the metrics count it.
  column(o, "clearance", log, [&](const StepRecord& r, std::size_t) {
    num(o, std::min(r.static_clearance, r.dynamic_clearance), 4);
  });
  column(o, "compute_us", log, [&](const StepRecord& r, std::size_t) { num(o, r.compute_us, 1); });
  column(o, "cube", log, [&](const StepRecord& r, std::size_t) {
    if (r.dynamic_position.allFinite()) vec(o, r.dynamic_position, 3);
    else o += "null";
  });
  if (plans.nodes > 0) {
    column(o, "plan", log, [&](const StepRecord&, std::size_t k) {
      o += '[';
      for (int j = 0; j < plans.nodes; ++j) {
        const Vector3& p = plans.positions[k * static_cast<std::size_t>(plans.nodes) + static_cast<std::size_t>(j)];
        if (j > 0) o += ',';
        if (p.allFinite()) vec(o, p, 3);
        else o += "null";
      }
      o += ']';
    });
  }
  o += "}}\n";
  return o;
}

}  // namespace

PlanRecorder::PlanRecorder(const Controller& controller, const Scenario& scenario) : controller_(&controller) {
  plans_.nodes = scenario.controller.horizon + 1;
  plans_.node_dt = scenario.controller.dt;
}

void PlanRecorder::on_step(const StepRecord& step) {
  (void)step;
  const Vector3 nan = Vector3::Constant(std::numeric_limits<double>::quiet_NaN());
  for (int j = 0; j < plans_.nodes; ++j)
    plans_.positions.push_back(controller_->planned_position(j * plans_.node_dt).value_or(nan));
}

void write_replay_html(std::ostream& out, const Scenario& scenario, const FlightLog& log, const FlightPlans& plans) {
  if (log.steps.empty())
    throw InvalidArgument("log.steps", "0 steps", "must hold the flight's steps (FlightRunOptions::keep_steps)");
  if (plans.nodes < 0 ||
      (plans.nodes > 0 && plans.positions.size() != log.steps.size() * static_cast<std::size_t>(plans.nodes)))
    throw InvalidArgument("plans", fmt::format("{} positions of {} nodes", plans.positions.size(), plans.nodes),
                          fmt::format("must hold nodes x {} (the log's steps) positions", log.steps.size()));
  const std::string_view page = asset(detail::kReplayTemplate, detail::kReplayTemplate_size);
  // The template's three markers, in this order, each replaced by its part.
  const std::string_view markers[] = {"/*@FLIGHT@*/", "/*@THREE@*/", "/*@REPLAY@*/"};
  std::size_t at = 0;
  for (std::size_t i = 0; i < 3; ++i) {
    const std::size_t m = page.find(markers[i], at);
    if (m == std::string_view::npos)
      throw std::logic_error(fmt::format("replay.html: marker {} missing or out of order", markers[i]));
    out << page.substr(at, m - at);
    if (i == 0) out << flight_json(scenario, log, plans);
    else if (i == 1) out << asset(detail::kThreeJs, detail::kThreeJs_size);
    else out << asset(detail::kReplayScript, detail::kReplayScript_size);
    at = m + markers[i].size();
  }
  out << page.substr(at);
  out.flush();
  if (!out) throw std::runtime_error("write_replay_html: the stream failed");
}

}  // namespace sightline
