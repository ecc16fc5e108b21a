#pragma once
// IpoptSolver: the interior-point reference/fallback solver for any NlpProblem.
// Only src/ipopt_solver.cpp sees Ipopt's headers (pimpl); this header is plain C++/Eigen.
// Defined in libsightline only when it was built with Ipopt (SIGHTLINE_HAS_IPOPT in
// sightline/config.hpp); without it the declarations compile but do not link.

#include <limits>
#include <memory>
#include <string>
#include <string_view>

#include <Eigen/Core>

#include "sightline/solvers/nlp_problem.hpp"

namespace sightline {

/// Which Hessian of the Lagrangian Ipopt factorises.
enum class IpoptHessian {
  exact_if_available,  ///< the problem's hessian_* callbacks (e.g. Gauss-Newton) if hessian_nonzeros() >= 0, else L-BFGS
  limited_memory,      ///< always Ipopt's L-BFGS approximation; hessian_* callbacks are never called
};

/// Ipopt's barrier-parameter update (option mu_strategy).
enum class IpoptMuStrategy {
  monotone,  ///< Fiacco-McCormick decrease (Ipopt's default)
  adaptive,  ///< adaptive mu; often fewer iterations, less robust
};

struct IpoptSettings {
  double tolerance = 1e-8;             ///< [-] Ipopt "tol": scaled overall NLP error to stop at
  double acceptable_tolerance = 1e-6;  ///< [-] Ipopt "acceptable_tol": "solved_acceptable" level
  int max_iterations = 3000;           ///< [iterations] Ipopt "max_iter"; 0 only evaluates the start
  double max_cpu_time_s = 1e6;         ///< [s] Ipopt "max_cpu_time"; process CPU time (all threads, getrusage)
  double max_wall_time_s = 0.0;        ///< [s] wall-clock limit from the start of solve(); 0 = none.
                                       ///< Ipopt is stopped after the first iteration (iteration 0
                                       ///< included) after which one more iteration would end past
                                       ///< it, predicted as long as the longest one so far and at
                                       ///< least iteration_time_estimate_s. Set-up before iteration 0
                                       ///< is not interruptible (IpoptResult::setup_time_us).
  double iteration_time_estimate_s = 0.0;  ///< [s] lower bound on the predicted iteration time above
  int print_level = 0;                 ///< [0..12] Ipopt console verbosity; 0 prints nothing, not even the banner
  IpoptHessian hessian = IpoptHessian::exact_if_available;  ///< [-] see IpoptHessian
  IpoptMuStrategy mu_strategy = IpoptMuStrategy::monotone;  ///< [-] see IpoptMuStrategy
  bool warm_start = false;  ///< [-] solve(p, IpoptWarmStart) also passes the multipliers (warm_start_init_point)
  /// [-] Ipopt "mu_init": the first barrier parameter. A start at a solution (a restart to
  /// check it) keeps its place with a small one; Ipopt's 0.1 first moves to the central path.
  double mu_init = 0.1;
  /// [-] Ipopt "bound_push" and "bound_frac" (and their warm_start_ forms): how far the start is
  /// moved into the interior of its bounds, absolute and relative, in (0, 0.5].
  double bound_push = 1e-2;

  /// Throws InvalidArgument naming the first bad field, e.g. "IpoptSettings.tolerance = -1: must be > 0".
  void validate() const;
};

enum class IpoptStatus {
  solved,              ///< converged to `tolerance`
  solved_acceptable,   ///< converged to `acceptable_tolerance` only
  max_iterations,      ///< hit max_iterations
  cpu_time_exceeded,   ///< hit max_cpu_time_s or max_wall_time_s
  infeasible,          ///< converged to a point of local infeasibility
  restoration_failed,  ///< the feasibility restoration phase failed
  invalid_problem,     ///< non-finite evaluations, wrong sizes/structure/bounds, bad warm start
  error,               ///< a callback threw, or any other Ipopt failure (see message)
};

[[nodiscard]] std::string_view to_string(IpoptStatus status) noexcept;

/// Everything one solve returns. Multipliers use Ipopt's convention, with the Lagrangian
///   L(w, lambda, z) = f(w) + lambda^T g(w) - z_lower^T (w - w_lb) + z_upper^T (w - w_ub),
/// so at a KKT point  grad f + J^T lambda - z_lower + z_upper = 0,  z_lower, z_upper >= 0,
/// lambda_i >= 0 if g_i is active at g_ub, lambda_i <= 0 if active at g_lb. This is the same
/// lambda that NlpProblem::hessian_values receives (sigma * H_f + sum_i lambda_i H_gi).
/// Ipopt 3.11 removes fixed variables (w_lb == w_ub) and returns z = 0 for them, so the
/// stationarity above holds only in the free components.
struct IpoptResult {
  IpoptStatus status = IpoptStatus::error;  ///< [-]
  std::string message;  ///< [-] Ipopt's EXIT text, plus the adapter's reason when it stopped Ipopt
  int iterations = 0;   ///< [iterations] Ipopt iterations taken
  double objective = std::numeric_limits<double>::quiet_NaN();  ///< [-] f(w) at the returned w
  Eigen::VectorXd w;        ///< [-] last iterate (the solution if solved); empty if Ipopt never started
  Eigen::VectorXd lambda;   ///< [-] constraint multipliers, size num_constraints() (sign: see above)
  Eigen::VectorXd z_lower;  ///< [-] lower-bound multipliers >= 0, size num_variables()
  Eigen::VectorXd z_upper;  ///< [-] upper-bound multipliers >= 0, size num_variables()
  double constraint_violation = std::numeric_limits<double>::quiet_NaN();  ///< [-] unscaled, max-norm
  double dual_infeasibility = std::numeric_limits<double>::quiet_NaN();    ///< [-] unscaled, max-norm
  double solve_time_us = 0.0;  ///< [us] wall time inside Ipopt, excluding the wait for the process lock
  double setup_time_us = 0.0;  ///< [us] from the start of solve() to the end of Ipopt's iteration 0 (0 if never reached)
  double longest_iteration_us = 0.0;  ///< [us] the longest Ipopt iteration after iteration 0
  bool exact_hessian = false;  ///< [-] true if the problem's Hessian callbacks were used

  [[nodiscard]] bool converged() const noexcept {
    return status == IpoptStatus::solved || status == IpoptStatus::solved_acceptable;
  }
};

/// A starting point. `w` replaces NlpProblem::initial_guess; the multipliers are used only
/// when IpoptSettings::warm_start is true, and then all three must be given with their sizes.
struct IpoptWarmStart {
  Eigen::VectorXd w;        ///< size num_variables()
  Eigen::VectorXd lambda;   ///< size num_constraints()
  Eigen::VectorXd z_lower;  ///< size num_variables()
  Eigen::VectorXd z_upper;  ///< size num_variables()

  /// Start from a previous solve of the same problem (e.g. the last control step).
  [[nodiscard]] static IpoptWarmStart from(const IpoptResult& previous) {
    return {previous.w, previous.lambda, previous.z_lower, previous.z_upper};
  }
};

/// Solves an NlpProblem with Ipopt (MUMPS linear solver).
///
/// Thread safety: Debian's Ipopt links sequential MUMPS, which has global state, and Ipopt
/// itself uses process-wide state (drand48, banner flag). Every solve therefore holds one
/// process-wide mutex: IpoptSolver instances on different threads work but run one at a
/// time. One instance must not be used from two threads at once without external locking.
///
/// solve() does not throw for anything the problem does: exceptions from NlpProblem
/// callbacks are caught inside the Ipopt callbacks (they never cross Ipopt's frames) and stop
/// the solve with status error; non-finite values and malformed sizes, structures or bounds
/// make the callback report failure to Ipopt (a non-finite trial point is backtracked by
/// Ipopt and may still converge; otherwise the status is invalid_problem).
class IpoptSolver {
 public:
  /// Validates the settings (throws InvalidArgument) and creates the IpoptApplication.
  explicit IpoptSolver(IpoptSettings settings = {});
  ~IpoptSolver();
  IpoptSolver(IpoptSolver&&) noexcept;
  IpoptSolver& operator=(IpoptSolver&&) noexcept;
  IpoptSolver(const IpoptSolver&) = delete;
  IpoptSolver& operator=(const IpoptSolver&) = delete;

  [[nodiscard]] const IpoptSettings& settings() const noexcept { return settings_; }
  /// Validates (throws InvalidArgument) and applies from the next solve on.
  void set_settings(const IpoptSettings& settings);

  /// Solve from problem.initial_guess().
  [[nodiscard]] IpoptResult solve(NlpProblem& problem);
  /// Solve from `start` (multipliers used only if settings().warm_start).
  [[nodiscard]] IpoptResult solve(NlpProblem& problem, const IpoptWarmStart& start);

 private:
  struct Impl;
  IpoptResult solve_impl(NlpProblem& problem, const IpoptWarmStart* start);

  IpoptSettings settings_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sightline
