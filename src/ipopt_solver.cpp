// The only translation unit that sees Ipopt: a TNLP adapter over NlpProblem and the
// IpoptSolver pimpl. Everything the problem reports is checked before it reaches Ipopt.

#include "sightline/solvers/ipopt_solver.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <mutex>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>

#include <fmt/format.h>

#include "sightline/core/error.hpp"

// Ipopt's include directory comes from an IMPORTED target, so CMake passes it as -isystem
// and its headers' own warnings (unused parameters in TNLP's defaults) are not reported.
#include <IpIpoptApplication.hpp>
#include <IpIpoptCalculatedQuantities.hpp>
#include <IpTNLP.hpp>

namespace sightline {

// ---- Settings and status: no Ipopt here, but defined next to the solver that uses them ----

void IpoptSettings::validate() const {
  check::positive("IpoptSettings.tolerance", tolerance);
  check::positive("IpoptSettings.acceptable_tolerance", acceptable_tolerance);
  if (max_iterations < 0)
    throw InvalidArgument("IpoptSettings.max_iterations", fmt::format("{}", max_iterations), "must be >= 0");
  check::positive("IpoptSettings.max_cpu_time_s", max_cpu_time_s);
  check::non_negative("IpoptSettings.max_wall_time_s", max_wall_time_s);
  check::non_negative("IpoptSettings.iteration_time_estimate_s", iteration_time_estimate_s);
  check::positive("IpoptSettings.mu_init", mu_init);
  if (!(bound_push > 0.0 && bound_push <= 0.5))
    throw InvalidArgument("IpoptSettings.bound_push", fmt::format("{}", bound_push), "must lie in (0, 0.5]");
  if (print_level < 0 || print_level > 12)
    throw InvalidArgument("IpoptSettings.print_level", fmt::format("{}", print_level), "must lie in [0, 12]");
  if (hessian != IpoptHessian::exact_if_available && hessian != IpoptHessian::limited_memory)
    throw InvalidArgument("IpoptSettings.hessian", fmt::format("{}", static_cast<int>(hessian)),
                          "must be exact_if_available or limited_memory");
  if (mu_strategy != IpoptMuStrategy::monotone && mu_strategy != IpoptMuStrategy::adaptive)
    throw InvalidArgument("IpoptSettings.mu_strategy", fmt::format("{}", static_cast<int>(mu_strategy)),
                          "must be monotone or adaptive");
}

std::string_view to_string(IpoptStatus status) noexcept {
  switch (status) {
    case IpoptStatus::solved: return "solved";
    case IpoptStatus::solved_acceptable: return "solved_acceptable";
    case IpoptStatus::max_iterations: return "max_iterations";
    case IpoptStatus::cpu_time_exceeded: return "cpu_time_exceeded";
    case IpoptStatus::infeasible: return "infeasible";
    case IpoptStatus::restoration_failed: return "restoration_failed";
    case IpoptStatus::invalid_problem: return "invalid_problem";
    case IpoptStatus::error: return "error";
  }
  return "unknown";
}

namespace {

using Ipopt::Index;
using Ipopt::Number;
static_assert(std::is_same_v<Index, int> && std::is_same_v<Number, double>,
              "the adapter maps Ipopt's arrays onto Eigen::VectorXi / VectorXd");

using Clock = std::chrono::steady_clock;
using Vec = Eigen::VectorXd;
using IVec = Eigen::VectorXi;
using MapVec = Eigen::Map<Vec>;
using MapCVec = Eigen::Map<const Vec>;
using MapIVec = Eigen::Map<IVec>;

Clock::duration to_duration(double seconds) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

// Sequential MUMPS and Ipopt's drand48/banner state are process-wide: one solve at a time.
std::mutex& ipopt_mutex() {
  static std::mutex m;
  return m;
}

IpoptStatus map_status(Ipopt::ApplicationReturnStatus s) {
  switch (s) {
    case Ipopt::Solve_Succeeded: return IpoptStatus::solved;
    case Ipopt::Solved_To_Acceptable_Level: return IpoptStatus::solved_acceptable;
    case Ipopt::Infeasible_Problem_Detected: return IpoptStatus::infeasible;
    case Ipopt::Maximum_Iterations_Exceeded: return IpoptStatus::max_iterations;
    case Ipopt::Maximum_CpuTime_Exceeded: return IpoptStatus::cpu_time_exceeded;
    case Ipopt::Restoration_Failed: return IpoptStatus::restoration_failed;
    case Ipopt::Not_Enough_Degrees_Of_Freedom:
    case Ipopt::Invalid_Problem_Definition:
    case Ipopt::Invalid_Number_Detected: return IpoptStatus::invalid_problem;
    default: return IpoptStatus::error;  // tiny step, diverging, step computation, exceptions, ...
  }
}

// Ipopt 3.11 prints these after "EXIT:" but has no API returning them.
std::string_view ipopt_text(Ipopt::ApplicationReturnStatus s) {
  switch (s) {
    case Ipopt::Solve_Succeeded: return "Optimal Solution Found.";
    case Ipopt::Solved_To_Acceptable_Level: return "Solved To Acceptable Level.";
    case Ipopt::Infeasible_Problem_Detected:
      return "Converged to a point of local infeasibility. Problem may be infeasible.";
    case Ipopt::Search_Direction_Becomes_Too_Small: return "Search Direction is becoming Too Small.";
    case Ipopt::Diverging_Iterates: return "Iterates diverging; problem might be unbounded.";
    case Ipopt::User_Requested_Stop: return "Stopping optimization at current point as requested by user.";
    case Ipopt::Feasible_Point_Found: return "Feasible point for square problem found.";
    case Ipopt::Maximum_Iterations_Exceeded: return "Maximum Number of Iterations Exceeded.";
    case Ipopt::Restoration_Failed: return "Restoration Failed!";
    case Ipopt::Error_In_Step_Computation: return "Error in step computation (regularization becomes too large?)!";
    case Ipopt::Maximum_CpuTime_Exceeded: return "Maximum CPU time exceeded.";
    case Ipopt::Not_Enough_Degrees_Of_Freedom: return "Problem has too few degrees of freedom.";
    case Ipopt::Invalid_Problem_Definition: return "Invalid problem definition.";
    case Ipopt::Invalid_Option: return "Invalid option encountered.";
    case Ipopt::Invalid_Number_Detected: return "Invalid number in NLP function or derivative detected.";
    case Ipopt::Unrecoverable_Exception: return "Some uncaught Ipopt exception encountered.";
    case Ipopt::NonIpopt_Exception_Thrown: return "Unknown Exception caught in Ipopt.";
    case Ipopt::Insufficient_Memory: return "Not enough memory.";
    case Ipopt::Internal_Error: return "INTERNAL ERROR: Unknown SolverReturn value - Notify IPOPT Authors.";
  }
  return "Unknown Ipopt return status.";
}

/// Index of the first non-finite entry, or -1.
template <class Derived>
Eigen::Index first_non_finite(const Eigen::DenseBase<Derived>& v) {
  for (Eigen::Index i = 0; i < v.size(); ++i)
    if (!std::isfinite(v.derived().coeff(i))) return i;
  return -1;
}

/// Everything about the problem that does not change during a solve, read and checked
/// before Ipopt starts so that a malformed problem never reaches it.
struct ProblemData {
  int n = 0, m = 0, nnz_jac = 0, nnz_hess = 0;
  bool exact_hessian = false;
  Vec w_lb, w_ub, g_lb, g_ub, w0;
  IVec jac_rows, jac_cols, hess_rows, hess_cols;
  Vec lambda0, z_lower0, z_upper0;  // used iff warm_multipliers
  bool warm_multipliers = false;
};

/// An empty string if fine, else the reason.
std::string check_bounds(std::string_view lo_name, const Vec& lo, std::string_view hi_name, const Vec& hi) {
  for (Eigen::Index i = 0; i < lo.size(); ++i) {
    if (std::isnan(lo[i]) || std::isnan(hi[i]))
      return fmt::format("NlpProblem::bounds: {}[{}] = {}, {}[{}] = {}: must not be NaN", lo_name, i, lo[i],
                         hi_name, i, hi[i]);
    if (lo[i] > hi[i])
      return fmt::format("NlpProblem::bounds: {}[{}] = {} > {}[{}] = {}", lo_name, i, lo[i], hi_name, i, hi[i]);
    if (lo[i] >= kInf || hi[i] <= -kInf)
      return fmt::format("NlpProblem::bounds: {}[{}] = {}, {}[{}] = {}: bound at infinity on the wrong side",
                         lo_name, i, lo[i], hi_name, i, hi[i]);
  }
  return {};
}

std::string check_triplets(std::string_view what, const IVec& rows, const IVec& cols, int n_rows, int n_cols,
                           bool lower_triangle) {
  for (Eigen::Index k = 0; k < rows.size(); ++k) {
    const int r = rows[k], c = cols[k];
    if (r < 0 || r >= n_rows || c < 0 || c >= n_cols)
      return fmt::format("NlpProblem::{}: entry {} = ({}, {}) outside {} x {}", what, k, r, c, n_rows, n_cols);
    if (lower_triangle && r < c)
      return fmt::format("NlpProblem::{}: entry {} = ({}, {}) is not in the lower triangle", what, k, r, c);
  }
  return {};
}

std::string check_size(std::string_view name, Eigen::Index actual, int expected) {
  if (actual == expected) return {};
  return fmt::format("IpoptWarmStart.{} has size {}, expected {}", name, actual, expected);
}

/// Reads the problem's fixed data. Returns the reason it is invalid (empty if fine); lets
/// exceptions from the problem propagate (we are not inside Ipopt yet). `stage` names the
/// callback being called, for the error message.
std::string read_problem(NlpProblem& p, const IpoptSettings& s, const IpoptWarmStart* start, ProblemData& d,
                         const char*& stage) {
  stage = "num_variables";
  d.n = p.num_variables();
  stage = "num_constraints";
  d.m = p.num_constraints();
  stage = "jacobian_nonzeros";
  d.nnz_jac = p.jacobian_nonzeros();
  if (d.n < 1) return fmt::format("NlpProblem::num_variables() = {}: must be >= 1", d.n);
  if (d.m < 0) return fmt::format("NlpProblem::num_constraints() = {}: must be >= 0", d.m);
  if (d.nnz_jac < 0) return fmt::format("NlpProblem::jacobian_nonzeros() = {}: must be >= 0", d.nnz_jac);

  d.exact_hessian = false;
  d.nnz_hess = 0;
  if (s.hessian == IpoptHessian::exact_if_available) {
    stage = "hessian_nonzeros";
    const int nnz = p.hessian_nonzeros();
    if (nnz < -1) return fmt::format("NlpProblem::hessian_nonzeros() = {}: must be >= -1", nnz);
    d.exact_hessian = nnz >= 0;
    d.nnz_hess = d.exact_hessian ? nnz : 0;
  }

  d.w_lb.resize(d.n);
  d.w_ub.resize(d.n);
  d.g_lb.resize(d.m);
  d.g_ub.resize(d.m);
  stage = "bounds";
  p.bounds(d.w_lb, d.w_ub, d.g_lb, d.g_ub);
  if (auto why = check_bounds("w_lb", d.w_lb, "w_ub", d.w_ub); !why.empty()) return why;
  if (auto why = check_bounds("g_lb", d.g_lb, "g_ub", d.g_ub); !why.empty()) return why;

  d.jac_rows.resize(d.nnz_jac);
  d.jac_cols.resize(d.nnz_jac);
  stage = "jacobian_structure";
  p.jacobian_structure(d.jac_rows, d.jac_cols);
  if (auto why = check_triplets("jacobian_structure", d.jac_rows, d.jac_cols, d.m, d.n, false); !why.empty())
    return why;
  d.hess_rows.resize(d.nnz_hess);
  d.hess_cols.resize(d.nnz_hess);
  if (d.exact_hessian) {
    stage = "hessian_structure";
    p.hessian_structure(d.hess_rows, d.hess_cols);
    if (auto why = check_triplets("hessian_structure", d.hess_rows, d.hess_cols, d.n, d.n, true); !why.empty())
      return why;
  }

  d.warm_multipliers = false;
  if (start == nullptr) {
    d.w0.resize(d.n);
    stage = "initial_guess";
    p.initial_guess(d.w0);
    if (const auto i = first_non_finite(d.w0); i >= 0)
      return fmt::format("NlpProblem::initial_guess: w0[{}] = {}: must be finite", i, d.w0[i]);
  } else {
    if (auto why = check_size("w", start->w.size(), d.n); !why.empty()) return why;
    if (const auto i = first_non_finite(start->w); i >= 0)
      return fmt::format("IpoptWarmStart.w[{}] = {}: must be finite", i, start->w[i]);
    d.w0 = start->w;
    if (s.warm_start) {
      if (auto why = check_size("lambda", start->lambda.size(), d.m); !why.empty()) return why;
      if (auto why = check_size("z_lower", start->z_lower.size(), d.n); !why.empty()) return why;
      if (auto why = check_size("z_upper", start->z_upper.size(), d.n); !why.empty()) return why;
      if (first_non_finite(start->lambda) >= 0 || first_non_finite(start->z_lower) >= 0 ||
          first_non_finite(start->z_upper) >= 0)
        return "IpoptWarmStart multipliers must be finite";
      d.lambda0 = start->lambda;
      d.z_lower0 = start->z_lower;
      d.z_upper0 = start->z_upper;
      d.warm_multipliers = true;
    }
  }
  return {};
}

/// The TNLP Ipopt calls. Every callback is noexcept in effect: problem exceptions are caught
/// here and turned into `false`, because they must not unwind through Ipopt (and MUMPS).
class NlpAdapter final : public Ipopt::TNLP {
 public:
  // Owns its data: Ipopt keeps the last TNLP alive until the next solve.
  NlpAdapter(NlpProblem& problem, ProblemData data) : problem_(problem), d_(std::move(data)) {}

  /// A callback threw: Ipopt was told to stop; the solve is an error.
  [[nodiscard]] bool threw() const { return threw_; }
  /// Why a callback last returned false (exception or non-finite value), empty if never.
  [[nodiscard]] const std::string& failure() const { return failure_; }
  [[nodiscard]] IpoptResult& result() { return result_; }
  [[nodiscard]] int last_iteration() const { return last_iteration_; }
  /// Times the iterations from `start` (the start of solve()) on.
  void set_start(Clock::time_point start) { last_callback_ = start; }
  /// Stop at the first iteration after which one more iteration, predicted to take as long as
  /// the longest so far and at least `iteration_estimate`, would end after `deadline`
  /// (IpoptSettings::max_wall_time_s and iteration_time_estimate_s).
  void set_deadline(Clock::time_point deadline, Clock::duration iteration_estimate) {
    deadline_ = deadline;
    has_deadline_ = true;
    longest_ = iteration_estimate;
  }
  [[nodiscard]] bool deadline_hit() const { return deadline_hit_; }
  /// [us] from the start of solve() to the first intermediate callback (Ipopt's iteration 0).
  [[nodiscard]] double setup_time_us() const { return setup_us_; }
  /// [us] the longest interval between two intermediate callbacks (one Ipopt iteration).
  [[nodiscard]] double longest_iteration_us() const { return longest_iteration_us_; }

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag, IndexStyleEnum& style) override {
    n = d_.n;
    m = d_.m;
    nnz_jac_g = d_.nnz_jac;
    nnz_h_lag = d_.nnz_hess;
    style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l, Number* g_u) override {
    MapVec(x_l, n) = d_.w_lb;
    MapVec(x_u, n) = d_.w_ub;
    MapVec(g_l, m) = d_.g_lb;
    MapVec(g_u, m) = d_.g_ub;
    return true;
  }

  bool get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number* z_l, Number* z_u, Index m,
                          bool init_lambda, Number* lambda) override {
    if (init_x) MapVec(x, n) = d_.w0;
    if (init_z || init_lambda) {
      if (!d_.warm_multipliers) return fail("Ipopt asked for starting multipliers that were not given");
      if (init_z) {
        MapVec(z_l, n) = d_.z_lower0;
        MapVec(z_u, n) = d_.z_upper0;
      }
      if (init_lambda) MapVec(lambda, m) = d_.lambda0;
    }
    return true;
  }

  bool eval_f(Index n, const Number* x, bool /*new_x*/, Number& obj_value) override {
    return guarded("objective", [&] {
      obj_value = problem_.objective(MapCVec(x, n));
      return std::isfinite(obj_value) ? true : fail(fmt::format("NlpProblem::objective returned {}", obj_value));
    });
  }

  bool eval_grad_f(Index n, const Number* x, bool /*new_x*/, Number* grad_f) override {
    return guarded("gradient", [&] {
      MapVec grad(grad_f, n);
      problem_.gradient(MapCVec(x, n), grad);
      return finite_or_fail("gradient", grad);
    });
  }

  bool eval_g(Index n, const Number* x, bool /*new_x*/, Index m, Number* g) override {
    return guarded("constraints", [&] {
      MapVec gv(g, m);
      problem_.constraints(MapCVec(x, n), gv);
      return finite_or_fail("constraints", gv);
    });
  }

  bool eval_jac_g(Index n, const Number* x, bool /*new_x*/, Index /*m*/, Index nele_jac, Index* i_row,
                  Index* j_col, Number* values) override {
    if (values == nullptr) {  // structure call
      MapIVec(i_row, nele_jac) = d_.jac_rows;
      MapIVec(j_col, nele_jac) = d_.jac_cols;
      return true;
    }
    return guarded("jacobian_values", [&] {
      MapVec v(values, nele_jac);
      problem_.jacobian_values(MapCVec(x, n), v);
      return finite_or_fail("jacobian_values", v);
    });
  }

  bool eval_h(Index n, const Number* x, bool /*new_x*/, Number obj_factor, Index m, const Number* lambda,
              bool /*new_lambda*/, Index nele_hess, Index* i_row, Index* j_col, Number* values) override {
    if (!d_.exact_hessian) return false;  // not reached: Ipopt is in limited-memory mode then
    if (values == nullptr) {
      MapIVec(i_row, nele_hess) = d_.hess_rows;
      MapIVec(j_col, nele_hess) = d_.hess_cols;
      return true;
    }
    return guarded("hessian_values", [&] {
      MapVec v(values, nele_hess);
      problem_.hessian_values(MapCVec(x, n), obj_factor, MapCVec(lambda, m), v);
      return finite_or_fail("hessian_values", v);
    });
  }

  bool intermediate_callback(Ipopt::AlgorithmMode /*mode*/, Index iter, Number /*obj_value*/, Number /*inf_pr*/,
                             Number /*inf_du*/, Number /*mu*/, Number /*d_norm*/, Number /*regularization_size*/,
                             Number /*alpha_du*/, Number /*alpha_pr*/, Index /*ls_trials*/,
                             const Ipopt::IpoptData* /*ip_data*/,
                             Ipopt::IpoptCalculatedQuantities* /*ip_cq*/) override {
    last_iteration_ = iter;
    const Clock::time_point now = Clock::now();
    const Clock::duration took = now - last_callback_;
    last_callback_ = now;
    if (!seen_callback_) {
      seen_callback_ = true;
      setup_us_ = std::chrono::duration<double, std::micro>(took).count();
    } else {
      longest_iteration_us_ = std::max(longest_iteration_us_, std::chrono::duration<double, std::micro>(took).count());
      longest_ = std::max(longest_, took);
    }
    if (has_deadline_ && now + longest_ > deadline_) {
      deadline_hit_ = true;
      return false;  // User_Requested_Stop, reported as cpu_time_exceeded
    }
    // Backstop: after a throw every callback already returns false, which normally ends the
    // solve at once; this makes sure Ipopt cannot keep iterating (User_Requested_Stop).
    return !threw_;
  }

  void finalize_solution(Ipopt::SolverReturn /*status*/, Index n, const Number* x, const Number* z_l,
                         const Number* z_u, Index m, const Number* /*g*/, const Number* lambda, Number obj_value,
                         const Ipopt::IpoptData* /*ip_data*/, Ipopt::IpoptCalculatedQuantities* ip_cq) override {
    try {
      result_.objective = obj_value;
      if (x != nullptr) result_.w = MapCVec(x, n);
      if (z_l != nullptr) result_.z_lower = MapCVec(z_l, n);
      if (z_u != nullptr) result_.z_upper = MapCVec(z_u, n);
      if (lambda != nullptr) result_.lambda = MapCVec(lambda, m);
      if (ip_cq != nullptr) {
        result_.constraint_violation = ip_cq->unscaled_curr_nlp_constraint_violation(Ipopt::NORM_MAX);
        result_.dual_infeasibility = ip_cq->unscaled_curr_dual_infeasibility(Ipopt::NORM_MAX);
      }
      // Ipopt's obj_value is of its iterate before honor_original_bounds moves x back inside
      // the original bounds (up to 2.5e-8 relative apart on the paper's NLP): objective is f at
      // the returned w, as documented. Not after a callback threw (the problem is not called
      // again then), and Ipopt's value stays where f is not finite.
      if (x != nullptr && !threw_) {
        const double f = problem_.objective(result_.w);
        if (std::isfinite(f)) result_.objective = f;
      }
    } catch (...) {  // Ipopt exceptions do not derive from std::exception; the NaN defaults stay
    }
  }

 private:
  template <class F>
  bool guarded(const char* what, F&& f) noexcept {
    if (threw_) return false;  // already stopping: do not call the problem again
    try {
      return f();
    } catch (const std::exception& e) {
      threw_ = true;
      record(what, e.what());
    } catch (...) {
      threw_ = true;
      record(what, "a non-std::exception");
    }
    return false;
  }

  void record(const char* what, const char* why) noexcept {
    try {
      failure_ = fmt::format("NlpProblem::{} threw: {}", what, why);
    } catch (...) {
      failure_.clear();  // out of memory while formatting; the status still says error
    }
  }

  bool fail(std::string why) {
    failure_ = std::move(why);
    return false;
  }

  bool non_finite(const char* what, Eigen::Index i, double v) {
    return fail(fmt::format("NlpProblem::{} returned a non-finite value ([{}] = {})", what, i, v));
  }

  bool finite_or_fail(const char* what, const MapVec& v) {
    const auto i = first_non_finite(v);
    return i < 0 ? true : non_finite(what, i, v[i]);
  }

  NlpProblem& problem_;
  const ProblemData d_;
  IpoptResult result_;
  std::string failure_;
  bool threw_ = false;
  int last_iteration_ = 0;
  Clock::time_point last_callback_{};
  Clock::time_point deadline_{};
  Clock::duration longest_{};  // predicted length of the next iteration
  bool has_deadline_ = false;
  bool deadline_hit_ = false;
  bool seen_callback_ = false;
  double setup_us_ = 0.0;
  double longest_iteration_us_ = 0.0;
};

}  // namespace

// ---- IpoptSolver ----

struct IpoptSolver::Impl {
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app;

  Impl() {
    // Construction registers options and journals; keep it under the same lock as solves.
    std::lock_guard<std::mutex> lock(ipopt_mutex());
    app = new Ipopt::IpoptApplication();
  }
  ~Impl() {
    std::lock_guard<std::mutex> lock(ipopt_mutex());
    app = nullptr;  // releases the application and the last TNLP it still holds
  }
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;
  Impl(Impl&&) = delete;
  Impl& operator=(Impl&&) = delete;

  /// Sets every option we own, so nothing carries over from the previous solve.
  [[nodiscard]] bool set_options(const IpoptSettings& s, bool exact_hessian, bool warm_multipliers) {
    Ipopt::OptionsList& o = *app->Options();
    bool ok = true;
    ok &= o.SetNumericValue("tol", s.tolerance);
    ok &= o.SetNumericValue("acceptable_tol", s.acceptable_tolerance);
    ok &= o.SetIntegerValue("max_iter", s.max_iterations);
    ok &= o.SetNumericValue("max_cpu_time", s.max_cpu_time_s);
    ok &= o.SetIntegerValue("print_level", s.print_level);
    ok &= o.SetStringValue("sb", "yes");  // the banner ignores print_level
    ok &= o.SetStringValue("hessian_approximation", exact_hessian ? "exact" : "limited-memory");
    ok &= o.SetStringValue("mu_strategy", s.mu_strategy == IpoptMuStrategy::adaptive ? "adaptive" : "monotone");
    ok &= o.SetStringValue("warm_start_init_point", warm_multipliers ? "yes" : "no");
    ok &= o.SetNumericValue("mu_init", s.mu_init);
    ok &= o.SetNumericValue(warm_multipliers ? "warm_start_bound_push" : "bound_push", s.bound_push);
    ok &= o.SetNumericValue(warm_multipliers ? "warm_start_bound_frac" : "bound_frac", s.bound_push);
    // NlpProblem's "no bound" is +-kInf; Ipopt's default threshold is 1e19.
    ok &= o.SetNumericValue("nlp_lower_bound_inf", -kInf);
    ok &= o.SetNumericValue("nlp_upper_bound_inf", kInf);
    return ok;
  }
};

IpoptSolver::IpoptSolver(IpoptSettings settings) : settings_(std::move(settings)) {
  settings_.validate();
  impl_ = std::make_unique<Impl>();
}

IpoptSolver::~IpoptSolver() = default;
IpoptSolver::IpoptSolver(IpoptSolver&&) noexcept = default;
IpoptSolver& IpoptSolver::operator=(IpoptSolver&&) noexcept = default;

void IpoptSolver::set_settings(const IpoptSettings& settings) {
  settings.validate();
  settings_ = settings;
}

IpoptResult IpoptSolver::solve(NlpProblem& problem) { return solve_impl(problem, nullptr); }

IpoptResult IpoptSolver::solve(NlpProblem& problem, const IpoptWarmStart& start) {
  return solve_impl(problem, &start);
}

IpoptResult IpoptSolver::solve_impl(NlpProblem& problem, const IpoptWarmStart* start) {
  const Clock::time_point entry = Clock::now();  // max_wall_time_s counts from here
  IpoptResult fail;
  if (!impl_) {
    fail.message = "IpoptSolver used after being moved from";
    return fail;
  }

  // Outside the lock and outside Ipopt: read and check everything that is fixed.
  ProblemData data;
  const char* stage = "";
  try {
    if (auto why = read_problem(problem, settings_, start, data, stage); !why.empty()) {
      fail.status = IpoptStatus::invalid_problem;
      fail.message = std::move(why);
      return fail;
    }
  } catch (const std::exception& e) {
    fail.message = fmt::format("NlpProblem::{} threw: {}", stage, e.what());
    return fail;
  } catch (...) {
    fail.message = fmt::format("NlpProblem::{} threw a non-std::exception", stage);
    return fail;
  }

  const bool exact_hessian = data.exact_hessian;
  const bool warm_multipliers = data.warm_multipliers;
  auto* adapter = new NlpAdapter(problem, std::move(data));
  const Ipopt::SmartPtr<Ipopt::TNLP> tnlp = adapter;  // owns adapter from here on
  Ipopt::ApplicationReturnStatus status = Ipopt::Internal_Error;
  double elapsed_us = 0.0;
  {
    std::lock_guard<std::mutex> lock(ipopt_mutex());
    if (!impl_->set_options(settings_, exact_hessian, warm_multipliers)) {
      fail.message = "Ipopt rejected an option derived from IpoptSettings";
      return fail;
    }
    const auto t0 = Clock::now();
    adapter->set_start(entry);
    if (settings_.max_wall_time_s > 0.0)
      adapter->set_deadline(entry + to_duration(settings_.max_wall_time_s),
                            to_duration(settings_.iteration_time_estimate_s));
    // Initialize(stream) re-applies print_level to the console journal; an empty stream,
    // not Initialize(), so that a stray ./ipopt.opt cannot change the solve.
    std::istringstream no_options_file;
    status = impl_->app->Initialize(no_options_file);
    if (status == Ipopt::Solve_Succeeded) status = impl_->app->OptimizeTNLP(tnlp);
    elapsed_us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  }

  IpoptResult result = std::move(adapter->result());
  result.iterations = adapter->last_iteration();
  result.solve_time_us = elapsed_us;
  result.setup_time_us = adapter->setup_time_us();
  result.longest_iteration_us = adapter->longest_iteration_us();
  result.exact_hessian = exact_hessian;
  result.status = adapter->threw()          ? IpoptStatus::error
                  : adapter->deadline_hit() ? IpoptStatus::cpu_time_exceeded
                                            : map_status(status);
  result.message = adapter->deadline_hit() ? std::string("Maximum wall-clock time exceeded.")
                                           : std::string(ipopt_text(status));
  if (!adapter->failure().empty() && !result.converged())
    result.message += fmt::format(" [{}]", adapter->failure());
  return result;
}

}  // namespace sightline
