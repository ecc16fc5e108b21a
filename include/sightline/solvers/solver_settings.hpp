#pragma once
// The settings of the multiple-shooting solvers (RtiSolver, SqpSolver; solvers/shooting_solver.hpp),
// apart from the solvers themselves, so that a scenario's controller section
// (sim/scenario.hpp) takes its defaults from here without compiling a solver.

#include <string_view>

#include <fmt/format.h>

#include "sightline/config.hpp"
#include "sightline/core/error.hpp"
#include "sightline/ocp/ocp.hpp"  // HessianModel
#include "sightline/solvers/convexification.hpp"
#include "sightline/solvers/dense_qp.hpp"
#include "sightline/solvers/merit_line_search.hpp"

namespace sightline {

/// How the condensed QP's Hessian is factorised (docs/solver.md, section 3).
enum class QpFactorization {
  riccati,  ///< backward Riccati recursion over the stages: O(N) + O(N^2) small blocks (default)
  dense,    ///< the condensed H formed, then its dense Cholesky factorisation: O(N^3)
};

[[nodiscard]] constexpr std::string_view to_string(QpFactorization f) noexcept {
  switch (f) {
    case QpFactorization::riccati: return "riccati";
    case QpFactorization::dense: return "dense";
  }
  return "unknown";
}

/// Which QP each iteration solves (docs/qp.md, "The stage-wise path"; docs/performance.md for
/// the crossover).
enum class QpMethod {
  automatic,  ///< the faster for the solver and the horizon (kRtiStagewiseFromHorizon, kSqpStagewiseFromHorizon)
  condensed,  ///< full condensing onto the inputs and DenseQp: O(N^2) set-up, cheapest for short horizons
  stagewise,  ///< StagewiseQp on the Riccati recursion: O(N) set-up and O(N) per active-set change
};

[[nodiscard]] constexpr std::string_view to_string(QpMethod m) noexcept {
  switch (m) {
    case QpMethod::automatic: return "automatic";
    case QpMethod::condensed: return "condensed";
    case QpMethod::stagewise: return "stagewise";
  }
  return "unknown";
}

/// QpMethod::automatic takes the stage-wise QP from these horizons on, the measured crossovers
/// (docs/performance.md, "Cost linear in the horizon"): the real-time iteration's step is faster
/// stage-wise at every horizon measured (N = 5 to 160, 0 to 8 obstacles); SQP to convergence,
/// from N = 20 on: warm-started in a receding-horizon loop it is faster stage-wise at every N
/// measured, from hover (whose QPs change dozens of constraints, one sweep each) it is 7 %
/// slower at N = 10 and level at N = 20.
inline constexpr int kRtiStagewiseFromHorizon = 1;
inline constexpr int kSqpStagewiseFromHorizon = 20;

/// DenseQpSettings{} with report_residuals and record_times off: RtiSettings::qp's default.
[[nodiscard]] inline DenseQpSettings rti_qp_defaults() {
  DenseQpSettings s;
  s.report_residuals = false;
  s.record_times = false;
  return s;
}

/// The settings of both solvers (RtiSolver, SqpSolver); the fields marked solve() are the
/// SqpSolver's.
struct RtiSettings {
  double control_period = 0.01;      ///< time between feedback calls [s]; the warm start shifts by it
  double tolerance = 1e-6;           ///< solve(): bound on infeasibility and on the reduced gradient
                                     ///< of the Lagrangian, in the problem's units [-]
  int max_iterations = 200;          ///< solve(): SQP iterations [-]
  /// solve(): exact converges locally quadratically. The first QP of a call (no multipliers
  /// yet) takes the Gauss-Newton one; an exact condensed Hessian that is not positive definite
  /// is convexified (below). The real-time steps (prepare/feedback) always use Gauss-Newton.
  HessianModel solve_hessian = HessianModel::exact;
  /// solve(): what an exact condensed Hessian that is not positive definite becomes
  /// (solvers/convexification.hpp, docs/solver.md "Convexification"). Where the free inputs'
  /// block is indefinite too (or the data is not finite), the QP takes the Gauss-Newton Hessian.
  ConvexificationSettings convexification{};
  double time_budget_us = 0.0;       ///< solve(): wall-clock budget [us]; 0 = none. feedback() and
                                     ///< solve() skip the Ipopt fallback when it would not fit
  /// solve(): the L1-merit line search (solvers/merit_line_search.hpp, docs/solver.md
  /// "Globalisation").
  LineSearchSettings line_search{};
  double levenberg_marquardt = 1e-8; ///< added to the condensed Hessian's input diagonal [-]
  /// The QP's path: condensed (DenseQp) or stage-wise (StagewiseQp), the same solution to
  /// rounding where it is unique; automatic chooses by the solver and the horizon.
  QpMethod qp_method = QpMethod::automatic;
  /// The condensed path's factorisation: the same H either way, to rounding; riccati is the
  /// faster, increasingly so with N.
  QpFactorization qp_factorization = QpFactorization::riccati;
  /// The stage-wise path: a QP whose result StagewiseQp cannot certify (not solved, or its
  /// working set not held to StagewiseQp::kCertifyTolerance, as nearly dependent normals can
  /// cause) is condensed and solved again by DenseQp in the same step (RtiSummary::
  /// condensed_fallbacks counts them). It keeps the condensed path's storage, O(N^2) (about
  /// 30 MB at N = 160); false: O(N) storage, and such a QP counts as failed (a solved one that
  /// is not certain as max_iterations), so the failure policy answers for the step.
  bool stagewise_fallback = true;
  /// The dense QP's settings. The default is DenseQpSettings' without the QP's residuals and
  /// objective (report_residuals off), which the RTI does not read: they would cost about a
  /// third of the QP's solve in feedback(); and without its own times (record_times off): the
  /// RTI's SolverTimings cover the QP.
  DenseQpSettings qp = rti_qp_defaults();
  /// Failure policy: try Ipopt on the full NLP when the QP fails (needs a build with Ipopt;
  /// off by default because it allocates and takes milliseconds; the nominal path does not).
  bool ipopt_fallback = false;
  double ipopt_fallback_budget_s = 0.004;  ///< CPU-time limit of one fallback solve [s]
  /// feedback()/solve(): an x0 entry beyond +-this is invalid_input like a non-finite one (an
  /// estimator's garbage would otherwise become the trajectory) [state units]
  double state_limit = 1e6;

  void validate() const {
    check::non_negative("RtiSettings.control_period", control_period);
    check::positive("RtiSettings.tolerance", tolerance);
    if (max_iterations < 1)
      throw InvalidArgument("RtiSettings.max_iterations", fmt::format("{}", max_iterations), "must be >= 1");
    check::non_negative("RtiSettings.time_budget_us", time_budget_us);
    line_search.validate("RtiSettings.line_search");
    check::non_negative("RtiSettings.levenberg_marquardt", levenberg_marquardt);
    convexification.validate("RtiSettings.convexification");
    if (solve_hessian != HessianModel::gauss_newton && solve_hessian != HessianModel::exact)
      throw InvalidArgument("RtiSettings.solve_hessian", fmt::format("{}", static_cast<int>(solve_hessian)),
                            "must be gauss_newton or exact");
    if (qp_method != QpMethod::automatic && qp_method != QpMethod::condensed && qp_method != QpMethod::stagewise)
      throw InvalidArgument("RtiSettings.qp_method", fmt::format("{}", static_cast<int>(qp_method)),
                            "must be automatic, condensed or stagewise");
    if (qp_factorization != QpFactorization::riccati && qp_factorization != QpFactorization::dense)
      throw InvalidArgument("RtiSettings.qp_factorization", fmt::format("{}", static_cast<int>(qp_factorization)),
                            "must be riccati or dense");
    check::positive("RtiSettings.ipopt_fallback_budget_s", ipopt_fallback_budget_s);
    check::positive("RtiSettings.state_limit", state_limit);
    if (ipopt_fallback && !SIGHTLINE_HAS_IPOPT)
      throw InvalidArgument("RtiSettings.ipopt_fallback", "true", "needs Sightline built with Ipopt");
    qp.validate();
  }

  /// Whether a horizon of N nodes takes the stage-wise QP, in RtiSolver or (to_convergence) in
  /// SqpSolver.
  [[nodiscard]] bool stagewise_qp(int N, bool to_convergence = false) const noexcept {
    const int from = to_convergence ? kSqpStagewiseFromHorizon : kRtiStagewiseFromHorizon;
    return qp_method == QpMethod::stagewise || (qp_method == QpMethod::automatic && N >= from);
  }
};

}  // namespace sightline
