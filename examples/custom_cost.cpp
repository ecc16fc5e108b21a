// A user-defined cost term without hand-written derivatives: write the residual once as a
// templated functor and wrap it in sightline::AutoDiffCost, which differentiates it by forward
// automatic differentiation (docs/math.md, "Cost convention": the term contributes |r|^2).
// Two terms here: a preferred altitude and a heading towards the target. Each is evaluated at
// a few states and its Jacobians are compared with finite differences by sightline::check_term.
// Then the altitude term is added to the paper's problem (PaperOcpWith<AltitudeCost>), and
// that NMPC flies the default scenario through the same closed loop as the paper's, beside it.
#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>

#include <fmt/format.h>

#include <sightline/sightline.hpp>
#include <sightline/sim/flight.hpp>
#include <sightline/sim/nmpc_controller.hpp>

namespace {

using sightline::Environment;
using sightline::NodeContext;
using sightline::QuadrotorModel;

/// r = sqrt(w) (p_z - z_pref): keep to a preferred flight altitude.
struct PreferredAltitude {
  static constexpr int nr = 1;
  double altitude = 2.0;     ///< z_pref [m]
  double sqrt_weight = 3.0;  ///< sqrt(w) [1/m]

  template <class T>
  void operator()(const NodeContext&, const Environment&, const Eigen::Matrix<T, 9, 1>& x,
                  const Eigen::Matrix<T, 4, 1>&, Eigen::Matrix<T, 1, 1>& r) const {
    r[0] = T(sqrt_weight) * (x[QuadrotorModel::kPz] - T(altitude));
  }
};

/// r = sqrt(w) ((cos psi, sin psi) - b), b the horizontal unit vector from the vehicle to the
/// target: |r|^2 = 2 w (1 - cos(psi - bearing)), zero only when the nose points at the target
/// (unlike sin(psi - bearing), which also vanishes when it points away).
struct HeadingToTarget {
  static constexpr int nr = 2;
  double sqrt_weight = 2.0;  ///< sqrt(w) [-]
  double softening = 0.2;    ///< [m] keeps b smooth when the target is straight above or below

  template <class T>
  void operator()(const NodeContext&, const Environment& env, const Eigen::Matrix<T, 9, 1>& x,
                  const Eigen::Matrix<T, 4, 1>&, Eigen::Matrix<T, 2, 1>& r) const {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const T dx = T(env.target.x()) - x[QuadrotorModel::kPx];
    const T dy = T(env.target.y()) - x[QuadrotorModel::kPy];
    const T dist = sqrt(dx * dx + dy * dy + T(softening * softening));
    const T yaw = x[QuadrotorModel::kYaw];
    r[0] = T(sqrt_weight) * (cos(yaw) - dx / dist);
    r[1] = T(sqrt_weight) * (sin(yaw) - dy / dist);
  }
};

using AltitudeCost = sightline::AutoDiffCost<PreferredAltitude, QuadrotorModel>;
using HeadingCost = sightline::AutoDiffCost<HeadingToTarget, QuadrotorModel>;
static_assert(sightline::CostTerm<AltitudeCost, QuadrotorModel> && sightline::CostTerm<HeadingCost, QuadrotorModel>);

/// Evaluates one term with its Jacobians, prints them and checks them; returns true if they pass.
template <class Term>
bool evaluate_and_check(const Term& term, const NodeContext& node, const Environment& env,
                        const QuadrotorModel::State& x, const QuadrotorModel::Input& u) {
  typename Term::Residual r;
  typename Term::JacobianX Jx;
  typename Term::JacobianU Ju;
  term.evaluate(node, env, x, u, r, &Jx, &Ju);
  const sightline::DerivativeCheckSettings settings;  // central differences, tolerance 1e-6
  const sightline::DerivativeReport rep = sightline::check_term(term, node, env, x, u, settings);
  const bool ok = rep.ok(settings.tolerance);
  fmt::print("  {:<9} |r|^2 = {:9.4f}  |dr/dp_z| = {:6.4f}  |dr/dyaw| = {:6.4f}  check: {} ({})\n", term.name(),
             r.squaredNorm(), Jx.col(QuadrotorModel::kPz).norm(), Jx.col(QuadrotorModel::kYaw).norm(),
             ok ? "ok" : "FAILED", rep.to_string());
  return ok;
}

QuadrotorModel::State make_state(double px, double py, double pz, double roll, double pitch, double yaw) {
  QuadrotorModel::State x = QuadrotorModel::State::Zero();
  x[QuadrotorModel::kPx] = px;
  x[QuadrotorModel::kPy] = py;
  x[QuadrotorModel::kPz] = pz;
  x[QuadrotorModel::kRoll] = roll;
  x[QuadrotorModel::kPitch] = pitch;
  x[QuadrotorModel::kYaw] = yaw;
  return x;
}

}  // namespace

int main() {
  const AltitudeCost altitude("altitude", PreferredAltitude{});
  // The heading term also acts at the terminal node.
  const HeadingCost heading("heading", HeadingToTarget{}, sightline::TermNodes::all);

  Environment env;  // the target p_WL = (10, 0, 1) m
  const QuadrotorModel model;
  const QuadrotorModel::Input u = model.hover_input();

  struct Case {
    const char* what;
    QuadrotorModel::State x;
  };
  const Case cases[] = {
      {"hovering at 1 m, nose on the target", make_state(0.0, 0.0, 1.0, 0.0, 0.0, 0.0)},
      {"at the preferred 2 m, yawed 1 rad away", make_state(2.0, -1.0, 2.0, 0.0, 0.0, 1.0)},
      {"banked and climbing past it, yawed back", make_state(-3.0, 2.5, 3.5, 0.3, -0.2, 3.0)},
      {"half a metre from above the target", make_state(9.6, 0.3, 4.0, 0.1, 0.1, -2.0)},
  };

  bool all_ok = true;
  const NodeContext stage{1, 0.2, false};
  for (const Case& c : cases) {
    fmt::print("{} (p = ({:.2f}, {:.2f}, {:.2f}), yaw {:.2f} rad):\n", c.what, c.x[QuadrotorModel::kPx],
               c.x[QuadrotorModel::kPy], c.x[QuadrotorModel::kPz], c.x[QuadrotorModel::kYaw]);
    all_ok = evaluate_and_check(altitude, stage, env, c.x, u) && all_ok;
    all_ok = evaluate_and_check(heading, stage, env, c.x, u) && all_ok;
  }
  fmt::print("altitude acts at the terminal node: {}; heading: {}\n", altitude.active_at({10, 2.0, true}),
             heading.active_at({10, 2.0, true}));
  fmt::print("{}\n", all_ok ? "all derivative checks passed" : "a derivative check FAILED");

  // The paper's problem plus the altitude term, built from the scenario's controller section,
  // as the NMPC of a flight of the default scenario: the term pulls the flight towards its
  // preferred altitude against the navigation cost, which wins at the goal.
  const sightline::Scenario scenario = sightline::default_scenario();
  const PreferredAltitude preference;
  const auto paper = sightline::fly(scenario, scenario.seed);
  auto with_altitude = std::make_unique<sightline::NmpcController<sightline::PaperOcpWith<AltitudeCost>>>(
      sightline::make_scenario_ocp(scenario, AltitudeCost("altitude", preference)), scenario);
  const auto custom = sightline::Flight(scenario, scenario.seed, std::move(with_altitude)).run();
  const auto mean_offset = [&](const sightline::FlightLog& log) {
    double sum = 0.0;
    for (const auto& r : log.steps) sum += std::abs(r.position.z() - preference.altitude);
    return log.steps.empty() ? 0.0 : sum / static_cast<double>(log.steps.size());
  };
  fmt::print("paper's NMPC:      {}\n  mean |z - {:.1f} m| = {:.3f} m\n", sightline::flight_summary(paper),
             preference.altitude, mean_offset(paper));
  fmt::print("with the altitude: {}\n  mean |z - {:.1f} m| = {:.3f} m\n", sightline::flight_summary(custom),
             preference.altitude, mean_offset(custom));
  const bool flew = !custom.metrics.failed() && mean_offset(custom) < mean_offset(paper);
  if (!flew) fmt::print("the flight with the extra term FAILED or did not keep nearer its altitude\n");
  return all_ok && flew ? 0 : 1;
}
