#pragma once
// sightline::EmergencySolver: the NMPC's multi-start re-solve for emergencies (issue 29, item 5;
// EmergencySettings in sim/scenario.hpp). The real-time iteration takes one Newton step per
// control period from the shifted plan; when an obstacle appears on that plan, or the plan
// comes within an obstacle's margin, that one step starts from a plan that may pass on the wrong
// side or not at all. Here the NLP is solved by the SQP (solvers/sqp_solver.hpp, capped at
// max_iterations per start) from several starts built cheaply from the plan: the plan itself,
// the plan bent round the threatening obstacle to the left, right, over and under it by a
// smooth bump, and a braking plan. The best result wins by one rule (better()): feasible (every
// slack, defect and row violation within the tolerance) before infeasible, then the lower NLP
// objective, then the earlier start. Everything is sized at construction: no allocation in
// solve(). NmpcController (sim/nmpc_controller.hpp) hands the winner to the RTI.

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <span>
#include <vector>

#include "sightline/models/quadrotor_model.hpp"
#include "sightline/sim/scenario.hpp"
#include "sightline/solvers/sqp_solver.hpp"

namespace sightline {

/// OcpT: a problem on the QuadrotorModel state (positions and velocities are read and bent).
template <class OcpT>
class EmergencySolver {
 public:
  using State = typename OcpT::State;
  using Input = typename OcpT::Input;
  using M = QuadrotorModel;

  /// The obstacle and node of a plan nearest in d'Wd / d_min (the distance rows' measure).
  struct Threat {
    int obstacle = -1;  ///< -1: no obstacle
    int node = 0;       ///< 0..N
    double ratio = std::numeric_limits<double>::infinity();  ///< d'Wd / d_min there: below 1 is inside the margin
  };

  /// One start's outcome, as better() ranks it.
  struct Candidate {
    EmergencyGuess guess = EmergencyGuess::none;
    bool solved = false;    ///< the SQP's own solution (not its failure policy's command)
    bool feasible = false;  ///< solved, with slacks, defects and row violations within the tolerance
    double objective = std::numeric_limits<double>::infinity();  ///< NLP objective (costs plus slack penalties)
    double max_slack = 0.0;
    SolverStatus status = SolverStatus::invalid_input;
    int sqp_iterations = 0;
    int qp_iterations = 0;
  };

  /// What solve() did.
  struct Result {
    Candidate best{};       ///< the winner (best.guess none: no start solved)
    std::array<Candidate, kMaxEmergencyGuesses> candidates{};  ///< every start tried, in order (the first `starts`)
    int starts = 0;         ///< starts tried
    int solved_starts = 0;  ///< of which the SQP solved
    int feasible_starts = 0;
    int sqp_iterations = 0;  ///< summed over the starts
    int qp_iterations = 0;   ///< summed over the starts
    Input command = Input::Zero();  ///< the winner's u_0 (inside the bounds)
    double total_us = 0.0;          ///< [us] wall time of solve()
  };

  /// `ocp` gives the sizes (its scene is copied in at each solve()); `base` the SQP's settings
  /// (tolerance, Hessian, QP), of which the iteration cap and the time budget are replaced by
  /// the emergency's and the Ipopt fallback is off. Throws InvalidArgument on bad settings.
  EmergencySolver(const OcpT& ocp, const RtiSettings& base, const EmergencySettings& es)
      : es_(validated(es)), sqp_(ocp, sqp_settings(base, es)) {
    const int N = ocp.horizon();
    gx_.assign(static_cast<std::size_t>(N + 1), State::Zero());
    gu_.assign(static_cast<std::size_t>(N), ocp.hover());
    bx_ = gx_;
    bu_ = gu_;
  }

  [[nodiscard]] const EmergencySettings& settings() const noexcept { return es_; }
  [[nodiscard]] const Result& result() const noexcept { return res_; }
  /// The winner's trajectory (meaningful when result().best.solved).
  [[nodiscard]] const std::vector<State>& states() const noexcept { return bx_; }
  [[nodiscard]] const std::vector<Input>& inputs() const noexcept { return bu_; }
  [[nodiscard]] const SqpSolver<OcpT>& sqp() const noexcept { return sqp_; }

  /// The ranking: a before b when a is solved and b not, then feasible before infeasible, then
  /// the strictly lower objective (equal: the earlier start stays).
  [[nodiscard]] static bool better(const Candidate& a, const Candidate& b) noexcept {
    if (a.solved != b.solved) return a.solved;
    if (a.feasible != b.feasible) return a.feasible;
    return a.objective < b.objective;
  }

  /// The plan's node nearest an obstacle of `ocp` in d'Wd / d_min, with node 0 at x0 and each
  /// obstacle at its constant-velocity prediction at the node's time.
  [[nodiscard]] static Threat nearest_threat(const OcpT& ocp, std::span<const State> xs, const State& x0) {
    Threat t;
    const ObstacleSet& obs = ocp.environment().obstacles;
    for (int i = 0; i < obs.size(); ++i) {
      const Vector3& w = obs.weights(i);
      for (int k = 0; k < static_cast<int>(xs.size()); ++k) {
        const State& x = k == 0 ? x0 : xs[static_cast<std::size_t>(k)];
        const Vector3 d = x.template segment<3>(M::kPx) - obs.predicted_position(i, k * ocp.dt());
        const double r = d.cwiseAbs2().dot(w) / obs[i].d_min;
        if (r < t.ratio) t = Threat{i, k, r};
      }
    }
    return t;
  }

  /// Start `g` from the plan (xs, us) into (gx, gu), with node 0 at x0: the plan itself; bent
  /// by `offset` at the threat's node (left/right of the motion there, or up/down) with a
  /// raised-cosine bump and its velocity; or braking from x0 (velocity decaying with
  /// brake_time, the attitude level, hover inputs). The SQP closes the defects this leaves.
  void build_guess(EmergencyGuess g, const OcpT& ocp, const Threat& th, const State& x0, std::span<const State> xs,
                   std::span<const Input> us, std::vector<State>& gx, std::vector<Input>& gu) const {
    const int N = static_cast<int>(gu.size());
    const double dt = ocp.dt();
    std::copy(xs.begin(), xs.end(), gx.begin());
    std::copy(us.begin(), us.end(), gu.begin());
    gx[0] = x0;
    if (g == EmergencyGuess::brake) {
      const Vector3 p0 = x0.template segment<3>(M::kPx), v0 = x0.template segment<3>(M::kVx);
      const double tau = es_.brake_time;
      for (int k = 1; k <= N; ++k) {
        const double e = std::exp(-k * dt / tau);
        State& x = gx[static_cast<std::size_t>(k)];
        x.template segment<3>(M::kPx) = p0 + tau * (1.0 - e) * v0;
        x.template segment<3>(M::kVx) = e * v0;
        x[M::kRoll] = 0.0;
        x[M::kPitch] = 0.0;
        x[M::kYaw] = x0[M::kYaw];
      }
      for (auto& u : gu) u = ocp.hover();
      return;
    }
    if (g == EmergencyGuess::current || g == EmergencyGuess::none || th.obstacle < 0) return;
    const Vector3 dir = bend_direction(g, ocp, th, gx);
    const int kc = std::max(th.node, 1);
    const double h = std::max(kc, 2);  // half-width [nodes]
    for (int k = 1; k <= N; ++k) {
      const double s = (k - kc) / h;
      if (std::abs(s) >= 1.0) continue;
      const double w = 0.5 * (1.0 + std::cos(std::numbers::pi * s));
      const double dw = -0.5 * std::numbers::pi / (h * dt) * std::sin(std::numbers::pi * s);  // [1/s]
      State& x = gx[static_cast<std::size_t>(k)];
      x.template segment<3>(M::kPx) += es_.offset * w * dir;
      x.template segment<3>(M::kVx) += es_.offset * dw * dir;
    }
  }

  /// Every start in turn from the plan (xs, us) and the measured state x0 on the scene of
  /// `ocp` (copied into the SQP's problem), the best kept. Never throws on finite input;
  /// allocation-free.
  const Result& solve(const OcpT& ocp, const State& x0, std::span<const State> xs, std::span<const Input> us) {
    const auto t0 = std::chrono::steady_clock::now();
    res_ = Result{};
    sqp_.ocp() = ocp;  // the scene, references and last input of the step
    const Threat th = nearest_threat(ocp, xs, x0);
    for (int i = 0; i < es_.guesses; ++i) {
      if (i > 0 && es_.time_budget_us > 0.0 && us_since(t0) > es_.time_budget_us) break;
      const auto g = static_cast<EmergencyGuess>(i + 1);
      build_guess(g, ocp, th, x0, xs, us, gx_, gu_);
      sqp_.ocp().set_last_input(ocp.last_input());  // each start's rate bound from the same u_{-1}
      sqp_.set_initial_guess(gx_, gu_);
      const auto& sum = sqp_.solve(x0);
      Candidate c;
      c.guess = g;
      c.status = sum.status;
      c.solved = sum.source == CommandSource::optimal;
      c.objective = sum.objective;
      c.max_slack = sum.max_slack;
      c.sqp_iterations = sum.sqp_iterations;
      c.qp_iterations = sum.qp_iterations;
      const double tol = es_.feasibility_tolerance;
      c.feasible = c.solved && std::isfinite(sum.objective) && sum.max_slack <= tol && sum.defect <= tol &&
                   sum.constraint_violation <= tol;
      res_.candidates[static_cast<std::size_t>(i)] = c;
      ++res_.starts;
      res_.solved_starts += c.solved ? 1 : 0;
      res_.feasible_starts += c.feasible ? 1 : 0;
      res_.sqp_iterations += c.sqp_iterations;
      res_.qp_iterations += c.qp_iterations;
      if (c.solved && (res_.best.guess == EmergencyGuess::none || better(c, res_.best))) {
        res_.best = c;
        res_.command = sum.command;
        std::copy(sqp_.states().begin(), sqp_.states().end(), bx_.begin());
        std::copy(sqp_.inputs().begin(), sqp_.inputs().end(), bu_.begin());
      }
    }
    res_.total_us = us_since(t0);
    return res_;
  }

 private:
  static double us_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  }
  static const EmergencySettings& validated(const EmergencySettings& es) {
    es.validate();
    return es;
  }
  static RtiSettings sqp_settings(RtiSettings s, const EmergencySettings& es) {
    s.max_iterations = es.max_iterations;
    s.time_budget_us = es.time_budget_us;
    s.ipopt_fallback = false;  // a start that fails is a start lost, not a reason to run Ipopt
    return s;
  }

  /// Unit direction of a bend: left/right is horizontal, across the plan's motion at the
  /// threat's node (across the line to the obstacle when the plan hardly moves); over/under is
  /// world z.
  static Vector3 bend_direction(EmergencyGuess g, const OcpT& ocp, const Threat& th, const std::vector<State>& x) {
    if (g == EmergencyGuess::over) return Vector3::UnitZ();
    if (g == EmergencyGuess::under) return -Vector3::UnitZ();
    const int N = static_cast<int>(x.size()) - 1;
    const int a = std::max(th.node - 1, 0), b = std::min(th.node + 1, N);
    Vector3 along = x[static_cast<std::size_t>(b)].template segment<3>(M::kPx) -
                    x[static_cast<std::size_t>(a)].template segment<3>(M::kPx);
    along.z() = 0.0;
    if (along.norm() < 1e-3) {
      along = ocp.environment().obstacles.predicted_position(th.obstacle, th.node * ocp.dt()) -
              x[0].template segment<3>(M::kPx);
      along.z() = 0.0;
    }
    if (along.norm() < 1e-9) along = Vector3::UnitX();
    const Vector3 left = Vector3::UnitZ().cross(along).normalized();
    return g == EmergencyGuess::left ? left : Vector3(-left);
  }

  EmergencySettings es_;
  SqpSolver<OcpT> sqp_;
  std::vector<State> gx_, bx_;  // the start being tried, the best result
  std::vector<Input> gu_, bu_;
  Result res_{};
};

}  // namespace sightline
