// IpoptSolver on small NLPs with known answers, plus every failure path of the adapter.

#include "sightline/solvers/ipopt_solver.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <ostream>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "sightline/core/error.hpp"

namespace sightline {
namespace {

using Vec = Eigen::VectorXd;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// HS071, the Ipopt example:  min x0 x3 (x0 + x1 + x2) + x2
//   s.t. x0 x1 x2 x3 >= 25,  sum x_i^2 = 40,  1 <= x <= 5,  start (1, 5, 5, 1).
class Hs071 : public NlpProblem {
 public:
  int num_variables() const override { return 4; }
  int num_constraints() const override { return 2; }
  void bounds(VecRef w_lb, VecRef w_ub, VecRef g_lb, VecRef g_ub) const override {
    w_lb.setConstant(1.0);
    w_ub.setConstant(5.0);
    g_lb << 25.0, 40.0;
    g_ub << kInf, 40.0;
  }
  void initial_guess(VecRef w0) const override { w0 << 1.0, 5.0, 5.0, 1.0; }
  double objective(const CVecRef& x) override { return x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]; }
  void gradient(const CVecRef& x, VecRef g) override {
    g << x[0] * x[3] + x[3] * (x[0] + x[1] + x[2]), x[0] * x[3], x[0] * x[3] + 1.0, x[0] * (x[0] + x[1] + x[2]);
  }
  void constraints(const CVecRef& x, VecRef g) override {
    g << x.prod(), x.squaredNorm();
  }
  int jacobian_nonzeros() const override { return 8; }
  void jacobian_structure(IVecRef rows, IVecRef cols) const override {
    rows << 0, 0, 0, 0, 1, 1, 1, 1;
    cols << 0, 1, 2, 3, 0, 1, 2, 3;
  }
  void jacobian_values(const CVecRef& x, VecRef v) override {
    v << x[1] * x[2] * x[3], x[0] * x[2] * x[3], x[0] * x[1] * x[3], x[0] * x[1] * x[2], 2 * x[0], 2 * x[1],
        2 * x[2], 2 * x[3];
  }
  // Lower triangle, row by row: (0,0) (1,0) (1,1) (2,0) (2,1) (2,2) (3,0) (3,1) (3,2) (3,3).
  int hessian_nonzeros() const override { return 10; }
  void hessian_structure(IVecRef rows, IVecRef cols) const override {
    rows << 0, 1, 1, 2, 2, 2, 3, 3, 3, 3;
    cols << 0, 0, 1, 0, 1, 2, 0, 1, 2, 3;
  }
  void hessian_values(const CVecRef& x, double sigma, const CVecRef& l, VecRef v) override {
    ++hessian_calls;
    v.setZero();
    v[0] = sigma * 2 * x[3];
    v[1] = sigma * x[3];
    v[3] = sigma * x[3];
    v[6] = sigma * (2 * x[0] + x[1] + x[2]);
    v[7] = sigma * x[0];
    v[8] = sigma * x[0];
    v[1] += l[0] * x[2] * x[3];
    v[3] += l[0] * x[1] * x[3];
    v[4] += l[0] * x[0] * x[3];
    v[6] += l[0] * x[1] * x[2];
    v[7] += l[0] * x[0] * x[2];
    v[8] += l[0] * x[0] * x[1];
    v[0] += l[1] * 2;
    v[2] += l[1] * 2;
    v[5] += l[1] * 2;
    v[9] += l[1] * 2;
  }
  int hessian_calls = 0;
};

const Vec kHs071X = (Vec(4) << 1.0, 4.74299963, 3.82114998, 1.37940829).finished();
constexpr double kHs071F = 17.014017145;

// Rosenbrock, unconstrained, from (-1.2, 1); optimum (1, 1) with f = 0.
class Rosenbrock : public NlpProblem {
 public:
  explicit Rosenbrock(bool with_hessian) : with_hessian_(with_hessian) {}
  int num_variables() const override { return 2; }
  int num_constraints() const override { return 0; }
  void bounds(VecRef w_lb, VecRef w_ub, VecRef, VecRef) const override {
    w_lb.setConstant(-kInf);
    w_ub.setConstant(kInf);
  }
  void initial_guess(VecRef w0) const override { w0 << -1.2, 1.0; }
  double objective(const CVecRef& x) override {
    return 100 * std::pow(x[1] - x[0] * x[0], 2) + std::pow(1 - x[0], 2);
  }
  void gradient(const CVecRef& x, VecRef g) override {
    g << -400 * x[0] * (x[1] - x[0] * x[0]) - 2 * (1 - x[0]), 200 * (x[1] - x[0] * x[0]);
  }
  void constraints(const CVecRef&, VecRef) override {}
  int jacobian_nonzeros() const override { return 0; }
  void jacobian_structure(IVecRef, IVecRef) const override {}
  void jacobian_values(const CVecRef&, VecRef) override {}
  int hessian_nonzeros() const override { return with_hessian_ ? 3 : -1; }
  void hessian_structure(IVecRef rows, IVecRef cols) const override {
    rows << 0, 1, 1;
    cols << 0, 0, 1;
  }
  void hessian_values(const CVecRef& x, double sigma, const CVecRef&, VecRef v) override {
    v << sigma * (1200 * x[0] * x[0] - 400 * x[1] + 2), sigma * (-400 * x[0]), sigma * 200;
  }

 private:
  bool with_hessian_;
};

// x0^2 + x1^2 <= 1 and x0 + x1 >= 3 cannot both hold (max of x0 + x1 on the disc is sqrt 2).
class Infeasible : public NlpProblem {
 public:
  int num_variables() const override { return 2; }
  int num_constraints() const override { return 2; }
  void bounds(VecRef w_lb, VecRef w_ub, VecRef g_lb, VecRef g_ub) const override {
    w_lb.setConstant(-kInf);
    w_ub.setConstant(kInf);
    g_lb << -kInf, 3.0;
    g_ub << 1.0, kInf;
  }
  void initial_guess(VecRef w0) const override { w0 << 0.5, 0.5; }
  double objective(const CVecRef& x) override { return x.squaredNorm(); }
  void gradient(const CVecRef& x, VecRef g) override { g = 2 * x; }
  void constraints(const CVecRef& x, VecRef g) override { g << x.squaredNorm(), x.sum(); }
  int jacobian_nonzeros() const override { return 4; }
  void jacobian_structure(IVecRef rows, IVecRef cols) const override {
    rows << 0, 0, 1, 1;
    cols << 0, 1, 0, 1;
  }
  void jacobian_values(const CVecRef& x, VecRef v) override { v << 2 * x[0], 2 * x[1], 1.0, 1.0; }
  int hessian_nonzeros() const override { return 2; }
  void hessian_structure(IVecRef rows, IVecRef cols) const override {
    rows << 0, 1;
    cols << 0, 1;
  }
  void hessian_values(const CVecRef&, double sigma, const CVecRef& l, VecRef v) override {
    v.setConstant(2 * sigma + 2 * l[0]);
  }
};

// HS071 with a fault injected into one callback after `good_calls` normal calls.
enum class Where { objective, gradient, constraints, jacobian, hessian };
enum class Fault { throws, nan };

class FaultyHs071 : public Hs071 {
 public:
  FaultyHs071(Where where, Fault fault, int good_calls) : where_(where), fault_(fault), good_calls_(good_calls) {}

  double objective(const CVecRef& x) override {
    const double f = Hs071::objective(x);
    return inject(Where::objective) ? kNaN : f;
  }
  void gradient(const CVecRef& x, VecRef g) override {
    Hs071::gradient(x, g);
    if (inject(Where::gradient)) g[1] = kNaN;
  }
  void constraints(const CVecRef& x, VecRef g) override {
    Hs071::constraints(x, g);
    if (inject(Where::constraints)) g[0] = kNaN;
  }
  void jacobian_values(const CVecRef& x, VecRef v) override {
    Hs071::jacobian_values(x, v);
    if (inject(Where::jacobian)) v[2] = kNaN;
  }
  void hessian_values(const CVecRef& x, double sigma, const CVecRef& l, VecRef v) override {
    Hs071::hessian_values(x, sigma, l, v);
    if (inject(Where::hessian)) v[0] = kNaN;
  }

  int faults = 0;              // faults injected
  int calls_after_throw = 0;   // any callback reached after the first throw

 private:
  /// True if this call must return NaN; throws if the fault is a throw.
  bool inject(Where w) {
    if (fault_ == Fault::throws && faults > 0) ++calls_after_throw;
    if (w != where_ || calls_++ < good_calls_) return false;
    ++faults;
    if (fault_ == Fault::throws) throw std::runtime_error("boom from the test problem");
    return true;
  }
  Where where_;
  Fault fault_;
  int good_calls_;
  int calls_ = 0;
};

/// ||grad f + J^T lambda - z_lower + z_upper||_inf at the result: checks the documented signs.
double kkt_stationarity(Hs071& p, const IpoptResult& r) {
  if (r.w.size() != 4 || r.lambda.size() != 2 || r.z_lower.size() != 4 || r.z_upper.size() != 4)
    return std::numeric_limits<double>::infinity();
  Vec grad(4), jac(8);
  p.gradient(r.w, grad);
  p.jacobian_values(r.w, jac);
  Eigen::MatrixXd J(2, 4);
  J.row(0) = jac.head(4).transpose();
  J.row(1) = jac.tail(4).transpose();
  return (grad + J.transpose() * r.lambda - r.z_lower + r.z_upper).cwiseAbs().maxCoeff();
}

void expect_hs071_solution(const IpoptResult& r, double tol) {
  ASSERT_EQ(r.status, IpoptStatus::solved) << r.message;
  EXPECT_NEAR(r.objective, kHs071F, tol);
  ASSERT_EQ(r.w.size(), 4);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(r.w[i], kHs071X[i], tol) << "w[" << i << "]";
}

// ---------------------------------------------------------------------------------------

TEST(IpoptSolver, Hs071ExactHessian) {
  Hs071 p;
  IpoptSolver solver;
  const IpoptResult r = solver.solve(p);
  ASSERT_NO_FATAL_FAILURE(expect_hs071_solution(r, 1e-6));
  EXPECT_EQ(r.message, "Optimal Solution Found.");
  EXPECT_TRUE(r.exact_hessian);
  EXPECT_GT(p.hessian_calls, 0);
  EXPECT_GT(r.iterations, 0);
  EXPECT_GT(r.solve_time_us, 0.0);
  EXPECT_LT(r.constraint_violation, 1e-8);
  EXPECT_LT(r.dual_infeasibility, 1e-6);
  // Ipopt's signs: g0 >= 25 is active at its lower bound, so lambda0 < 0; x0 = 1 is at its
  // lower bound, so z_lower[0] > 0. Values as printed by Ipopt's own hs071 example.
  ASSERT_EQ(r.lambda.size(), 2);
  EXPECT_NEAR(r.lambda[0], -0.55229366, 1e-6);
  EXPECT_NEAR(r.lambda[1], 0.16146857, 1e-6);
  ASSERT_EQ(r.z_lower.size(), 4);
  ASSERT_EQ(r.z_upper.size(), 4);
  EXPECT_NEAR(r.z_lower[0], 1.08787121, 1e-6);
  EXPECT_TRUE((r.z_lower.array() >= 0).all() && (r.z_upper.array() >= 0).all());
  EXPECT_LT(kkt_stationarity(p, r), 1e-6);
  // The objective is f at the returned w, bit for bit (Ipopt's own value is of its iterate
  // before the final move into the original bounds).
  EXPECT_EQ(r.objective, p.objective(r.w));
}

TEST(IpoptSolver, Hs071LimitedMemoryNeverCallsTheHessian) {
  Hs071 p;
  IpoptSettings s;
  s.hessian = IpoptHessian::limited_memory;
  IpoptSolver solver(s);
  const IpoptResult r = solver.solve(p);
  ASSERT_NO_FATAL_FAILURE(expect_hs071_solution(r, 1e-5));
  EXPECT_FALSE(r.exact_hessian);
  EXPECT_EQ(p.hessian_calls, 0);
  EXPECT_LT(kkt_stationarity(p, r), 1e-5);
}

TEST(IpoptSolver, RosenbrockUnconstrainedExactHessian) {
  Rosenbrock p(true);
  IpoptSolver solver;
  const IpoptResult r = solver.solve(p);
  ASSERT_EQ(r.status, IpoptStatus::solved) << r.message;
  EXPECT_TRUE(r.exact_hessian);
  EXPECT_NEAR(r.w[0], 1.0, 1e-7);
  EXPECT_NEAR(r.w[1], 1.0, 1e-7);
  EXPECT_LT(r.objective, 1e-12);
  EXPECT_EQ(r.lambda.size(), 0);
}

TEST(IpoptSolver, ProblemWithoutHessianFallsBackToLimitedMemory) {
  Rosenbrock p(false);
  IpoptSolver solver;  // exact_if_available
  const IpoptResult r = solver.solve(p);
  ASSERT_EQ(r.status, IpoptStatus::solved) << r.message;
  EXPECT_FALSE(r.exact_hessian);
  EXPECT_NEAR(r.w[0], 1.0, 1e-5);
  EXPECT_NEAR(r.w[1], 1.0, 1e-5);
}

TEST(IpoptSolver, InfeasibleProblemIsReportedInfeasible) {
  Infeasible p;
  IpoptSolver solver;
  const IpoptResult r = solver.solve(p);
  EXPECT_EQ(r.status, IpoptStatus::infeasible) << to_string(r.status) << ": " << r.message;
  EXPECT_FALSE(r.converged());
  EXPECT_GT(r.constraint_violation, 0.1);
}

TEST(IpoptSolver, MaxIterationsStopsAtTheLimit) {
  Hs071 p;
  IpoptSettings s;
  s.max_iterations = 2;
  IpoptSolver solver(s);
  const IpoptResult r = solver.solve(p);
  EXPECT_EQ(r.status, IpoptStatus::max_iterations) << r.message;
  EXPECT_EQ(r.iterations, 2);
  EXPECT_EQ(r.w.size(), 4);  // the last iterate is still returned
}

TEST(IpoptSolver, CpuTimeLimitStopsTheSolve) {
  Rosenbrock p(true);
  IpoptSettings s;
  s.max_cpu_time_s = 1e-9;
  IpoptSolver solver(s);
  const IpoptResult r = solver.solve(p);
  EXPECT_EQ(r.status, IpoptStatus::cpu_time_exceeded) << r.message;
}

// The wall-clock limit predicts the next iteration: it stops where one more iteration, as long
// as the longest so far and at least iteration_time_estimate_s, would end past the limit.
// Asserted through the iteration count only (no timing in unit tests).
TEST(IpoptSolver, WallTimeLimitStopsBeforeAnIterationThatCannotFit) {
  Rosenbrock p(true);
  IpoptSettings s;
  s.max_wall_time_s = 1e-9;  // already past at iteration 0
  IpoptSolver solver(s);
  IpoptResult r = solver.solve(p);
  EXPECT_EQ(r.status, IpoptStatus::cpu_time_exceeded) << r.message;
  EXPECT_EQ(r.iterations, 0);
  EXPECT_GT(r.setup_time_us, 0.0);
  // A generous limit, but an iteration predicted to take longer than all of it: stop at once.
  s.max_wall_time_s = 100.0;
  s.iteration_time_estimate_s = 1000.0;
  solver.set_settings(s);
  r = solver.solve(p);
  EXPECT_EQ(r.status, IpoptStatus::cpu_time_exceeded) << r.message;
  EXPECT_EQ(r.iterations, 0);
  // Without the estimate the same limit lets it converge, and the iterations were timed.
  s.iteration_time_estimate_s = 0.0;
  solver.set_settings(s);
  r = solver.solve(p);
  EXPECT_TRUE(r.converged()) << r.message;
  EXPECT_GE(r.iterations, 2);
  EXPECT_GT(r.longest_iteration_us, 0.0);
  EXPECT_GT(r.setup_time_us, 0.0);
}

TEST(IpoptSolver, OptionsDoNotLeakBetweenSolves) {
  Hs071 p;
  IpoptSettings s;
  s.max_iterations = 2;
  IpoptSolver solver(s);
  ASSERT_EQ(solver.solve(p).status, IpoptStatus::max_iterations);
  solver.set_settings(IpoptSettings{});
  ASSERT_NO_FATAL_FAILURE(expect_hs071_solution(solver.solve(p), 1e-6));
}

// ---- Failures inside callbacks ----

struct FaultCase {
  Where where;
  int good_calls;
  const char* name;
};
void PrintTo(const FaultCase& c, std::ostream* os) { *os << c.name << " after " << c.good_calls << " good calls"; }

class ThrowingCallback : public ::testing::TestWithParam<FaultCase> {};

TEST_P(ThrowingCallback, BecomesErrorStatusAndStopsCallingTheProblem) {
  const FaultCase c = GetParam();
  FaultyHs071 p(c.where, Fault::throws, c.good_calls);
  IpoptSolver solver;
  const IpoptResult r = solver.solve(p);  // must return, not terminate or unwind through Ipopt
  ASSERT_EQ(p.faults, 1);
  EXPECT_EQ(r.status, IpoptStatus::error) << r.message;
  EXPECT_NE(r.message.find("boom from the test problem"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find(c.name), std::string::npos) << r.message;
  EXPECT_EQ(p.calls_after_throw, 0);
  // The same solver is still usable.
  Hs071 good;
  ASSERT_NO_FATAL_FAILURE(expect_hs071_solution(solver.solve(good), 1e-6));
}

INSTANTIATE_TEST_SUITE_P(
    IpoptSolver, ThrowingCallback,
    ::testing::Values(FaultCase{Where::objective, 0, "objective"}, FaultCase{Where::objective, 3, "objective"},
                      FaultCase{Where::gradient, 2, "gradient"}, FaultCase{Where::constraints, 0, "constraints"},
                      FaultCase{Where::jacobian, 2, "jacobian_values"},
                      FaultCase{Where::hessian, 1, "hessian_values"}),
    [](const auto& tp) { return std::string(tp.param.name) + "_after_" + std::to_string(tp.param.good_calls); });

class NanCallback : public ::testing::TestWithParam<FaultCase> {};

TEST_P(NanCallback, EveryCallNonFiniteIsNotSolved) {
  const FaultCase c = GetParam();
  FaultyHs071 p(c.where, Fault::nan, c.good_calls);
  IpoptSolver solver;
  const IpoptResult r = solver.solve(p);
  EXPECT_GT(p.faults, 0);
  EXPECT_FALSE(r.converged()) << to_string(r.status) << ": " << r.message;
  EXPECT_EQ(r.status, IpoptStatus::invalid_problem) << r.message;
  EXPECT_NE(r.message.find(c.name), std::string::npos) << r.message;
}

INSTANTIATE_TEST_SUITE_P(
    IpoptSolver, NanCallback,
    ::testing::Values(FaultCase{Where::objective, 0, "objective"}, FaultCase{Where::gradient, 0, "gradient"},
                      FaultCase{Where::constraints, 0, "constraints"},
                      FaultCase{Where::jacobian, 0, "jacobian_values"},
                      FaultCase{Where::hessian, 0, "hessian_values"}),
    [](const auto& tp) { return std::string(tp.param.name); });

// ---- Malformed problems never reach Ipopt ----

class BadJacobianStructure : public Hs071 {
 public:
  void jacobian_structure(IVecRef rows, IVecRef cols) const override {
    Hs071::jacobian_structure(rows, cols);
    rows[5] = 2;  // only rows 0 and 1 exist
  }
};

class UpperTriangleHessian : public Hs071 {
 public:
  void hessian_structure(IVecRef rows, IVecRef cols) const override {
    Hs071::hessian_structure(rows, cols);
    std::swap(rows[1], cols[1]);
  }
};

class CrossedBounds : public Hs071 {
 public:
  void bounds(VecRef w_lb, VecRef w_ub, VecRef g_lb, VecRef g_ub) const override {
    Hs071::bounds(w_lb, w_ub, g_lb, g_ub);
    w_lb[2] = 6.0;
  }
};

class ThrowingSize : public Hs071 {
 public:
  int num_constraints() const override { throw std::logic_error("no size today"); }
};

TEST(IpoptSolver, MalformedProblemIsInvalid) {
  IpoptSolver solver;
  BadJacobianStructure jac;
  IpoptResult r = solver.solve(jac);
  EXPECT_EQ(r.status, IpoptStatus::invalid_problem);
  EXPECT_NE(r.message.find("jacobian_structure: entry 5 = (2, 1)"), std::string::npos) << r.message;

  UpperTriangleHessian hess;
  r = solver.solve(hess);
  EXPECT_EQ(r.status, IpoptStatus::invalid_problem);
  EXPECT_NE(r.message.find("lower triangle"), std::string::npos) << r.message;

  CrossedBounds crossed;
  r = solver.solve(crossed);
  EXPECT_EQ(r.status, IpoptStatus::invalid_problem);
  EXPECT_NE(r.message.find("w_lb[2] = 6 > w_ub[2] = 5"), std::string::npos) << r.message;

  ThrowingSize throwing;
  r = solver.solve(throwing);
  EXPECT_EQ(r.status, IpoptStatus::error);
  EXPECT_NE(r.message.find("NlpProblem::num_constraints threw: no size today"), std::string::npos) << r.message;
}

TEST(IpoptSolver, WarmStartOfWrongSizeIsInvalid) {
  Hs071 p;
  IpoptSettings s;
  s.warm_start = true;
  IpoptSolver solver(s);
  IpoptWarmStart start = IpoptWarmStart::from(solver.solve(p));
  start.lambda.resize(3);
  const IpoptResult r = solver.solve(p, start);
  EXPECT_EQ(r.status, IpoptStatus::invalid_problem);
  EXPECT_NE(r.message.find("IpoptWarmStart.lambda has size 3, expected 2"), std::string::npos) << r.message;
}

// ---- Warm start ----

TEST(IpoptSolver, WarmStartFromTheSolutionConvergesFaster) {
  Hs071 p;
  IpoptSettings s;
  s.warm_start = true;
  IpoptSolver solver(s);
  const IpoptResult cold = solver.solve(p);
  ASSERT_NO_FATAL_FAILURE(expect_hs071_solution(cold, 1e-6));
  const IpoptResult warm = solver.solve(p, IpoptWarmStart::from(cold));
  ASSERT_NO_FATAL_FAILURE(expect_hs071_solution(warm, 1e-6));
  EXPECT_LT(warm.iterations, cold.iterations);
}

TEST(IpoptSolver, PrimalOnlyStartIsUsedWithoutMultipliers) {
  Hs071 p;
  IpoptSolver solver;  // warm_start = false: multipliers are not needed
  IpoptWarmStart start;
  start.w = kHs071X;
  const IpoptResult r = solver.solve(p, start);
  ASSERT_NO_FATAL_FAILURE(expect_hs071_solution(r, 1e-6));
}

// ---- Settings ----

TEST(IpoptSolver, RestartAtTheSolutionWithASmallBarrierStaysThere) {
  // From HS071's solution, Ipopt's default start (mu 0.1, bound push 1e-2) first moves to the
  // central path and takes several iterations back; mu_init and bound_push small keep it there.
  Hs071 p;
  IpoptSettings is;
  is.tolerance = 1e-9;
  const IpoptResult cold = IpoptSolver(is).solve(p, IpoptWarmStart{kHs071X, {}, {}, {}});
  is.mu_init = 1e-9;
  is.bound_push = 1e-9;
  const IpoptResult tight = IpoptSolver(is).solve(p, IpoptWarmStart{kHs071X, {}, {}, {}});
  ASSERT_TRUE(cold.converged()) << cold.message;
  ASSERT_TRUE(tight.converged()) << tight.message;
  expect_hs071_solution(tight, 1e-6);
  EXPECT_LT(tight.iterations, cold.iterations);
}

TEST(IpoptSettings, DefaultsAreValid) {
  const IpoptSettings s;
  EXPECT_NO_THROW(s.validate());
  EXPECT_EQ(s.tolerance, 1e-8);
  EXPECT_EQ(s.print_level, 0);
}

TEST(IpoptSettings, ValidateNamesTheBadField) {
  struct Bad {
    const char* field;
    IpoptSettings s;
  };
  std::vector<Bad> cases;
  auto with = [&](const char* field, auto&& edit) {
    IpoptSettings s;
    edit(s);
    cases.push_back({field, s});
  };
  with("IpoptSettings.tolerance", [](IpoptSettings& s) { s.tolerance = -1.0; });
  with("IpoptSettings.tolerance", [](IpoptSettings& s) { s.tolerance = kNaN; });
  with("IpoptSettings.acceptable_tolerance", [](IpoptSettings& s) { s.acceptable_tolerance = 0.0; });
  with("IpoptSettings.max_iterations", [](IpoptSettings& s) { s.max_iterations = -1; });
  with("IpoptSettings.max_cpu_time_s", [](IpoptSettings& s) { s.max_cpu_time_s = 0.0; });
  with("IpoptSettings.max_wall_time_s", [](IpoptSettings& s) { s.max_wall_time_s = -1.0; });
  with("IpoptSettings.iteration_time_estimate_s", [](IpoptSettings& s) { s.iteration_time_estimate_s = kNaN; });
  with("IpoptSettings.print_level", [](IpoptSettings& s) { s.print_level = 13; });
  with("IpoptSettings.hessian", [](IpoptSettings& s) { s.hessian = static_cast<IpoptHessian>(7); });
  with("IpoptSettings.mu_strategy", [](IpoptSettings& s) { s.mu_strategy = static_cast<IpoptMuStrategy>(-1); });
  with("IpoptSettings.mu_init", [](IpoptSettings& s) { s.mu_init = 0.0; });
  with("IpoptSettings.bound_push", [](IpoptSettings& s) { s.bound_push = 0.6; });
  with("IpoptSettings.bound_push", [](IpoptSettings& s) { s.bound_push = kNaN; });
  for (const Bad& c : cases) {
    try {
      c.s.validate();
      ADD_FAILURE() << c.field << ": no exception";
    } catch (const InvalidArgument& e) {
      EXPECT_EQ(e.field(), c.field);
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
  IpoptSettings bad;
  bad.tolerance = -1.0;
  EXPECT_THROW(IpoptSolver{bad}, InvalidArgument);
  IpoptSolver solver;
  EXPECT_THROW(solver.set_settings(bad), InvalidArgument);
  EXPECT_EQ(solver.settings().tolerance, 1e-8);  // unchanged
}

TEST(IpoptSettings, StatusNamesAreDistinct) {
  const std::vector<IpoptStatus> all = {IpoptStatus::solved,           IpoptStatus::solved_acceptable,
                                        IpoptStatus::max_iterations,   IpoptStatus::cpu_time_exceeded,
                                        IpoptStatus::infeasible,       IpoptStatus::restoration_failed,
                                        IpoptStatus::invalid_problem,  IpoptStatus::error};
  for (std::size_t i = 0; i < all.size(); ++i)
    for (std::size_t j = i + 1; j < all.size(); ++j) EXPECT_NE(to_string(all[i]), to_string(all[j]));
  EXPECT_EQ(to_string(IpoptStatus::invalid_problem), "invalid_problem");
}

// ---- Process-level behaviour ----

// In a fresh process (the banner is printed at most once per process): nothing on stdout.
TEST(IpoptSolverDeathTest, DefaultSettingsPrintNothing) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(
      {
        ::testing::internal::CaptureStdout();
        Hs071 p;
        IpoptSolver solver;
        const bool solved = solver.solve(p).status == IpoptStatus::solved;
        const std::string out = ::testing::internal::GetCapturedStdout();
        std::fprintf(stderr, "stdout: [%s]\n", out.c_str());
        std::exit(solved && out.empty() ? 0 : 1);
      },
      ::testing::ExitedWithCode(0), "stdout: \\[\\]");
}

TEST(IpoptSolver, TwoSolversOnTwoThreadsBothSolveHs071) {
  constexpr int kSolves = 10;
  std::vector<IpoptResult> results[2];
  auto work = [&](int t) {
    IpoptSolver solver;
    for (int k = 0; k < kSolves; ++k) {
      Hs071 p;
      results[t].push_back(solver.solve(p));
    }
  };
  std::thread a(work, 0), b(work, 1);
  a.join();
  b.join();
  for (const auto& rs : results) {
    ASSERT_EQ(rs.size(), static_cast<std::size_t>(kSolves));
    for (const IpoptResult& r : rs) ASSERT_NO_FATAL_FAILURE(expect_hs071_solution(r, 1e-6));
  }
}

}  // namespace
}  // namespace sightline
