// Tests for sightline::DenseQp. Properties, not stored answers: KKT conditions on seeded random
// QPs, planted solutions recovered, degenerate and infeasible cases, warm start, invalid input,
// and no heap allocation in set_matrices()/solve() after construction.

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>

// Eigen's assertions are compiled out in Release, and with them the EIGEN_RUNTIME_NO_MALLOC
// check. Route every Eigen assertion in this file to a counter so the guard stays armed (and
// index checks too); the fixture fails any test during which one fired.
namespace dense_qp_test {
inline std::atomic<int> eigen_assert_failures{0};
inline std::atomic<bool> assert_expected{false};  // set by the test that checks the guard itself
inline void on_eigen_assert(const char* what) noexcept {
  ++eigen_assert_failures;
  if (!assert_expected) std::fprintf(stderr, "eigen_assert failed: %s\n", what);
}
// Counting global operator new: catches allocations outside Eigen as well.
inline std::atomic<bool> counting_new{false};
inline std::atomic<long> new_calls{0};
}  // namespace dense_qp_test

#define EIGEN_RUNTIME_NO_MALLOC
#define eigen_assert(x) ((x) ? static_cast<void>(0) : ::dense_qp_test::on_eigen_assert(#x))

[[gnu::noinline]] void* operator new(std::size_t size) {
  if (dense_qp_test::counting_new.load(std::memory_order_relaxed)) ++dense_qp_test::new_calls;
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
[[gnu::noinline]] void operator delete(void* p) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete(void* p, std::size_t /*size*/) noexcept { std::free(p); }

#include <algorithm>
#include <array>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/QR>
#include <gtest/gtest.h>

#include "sightline/solvers/dense_qp.hpp"

namespace sightline {
// gtest prints statuses by name.
inline void PrintTo(QpStatus s, std::ostream* os) { *os << to_string(s); }
}  // namespace sightline

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using Eigen::VectorXi;
using sightline::DenseQp;
using sightline::DenseQpResults;
using sightline::DenseQpSettings;
using sightline::HessianTriangle;
using sightline::kInf;
using sightline::QpStatus;
using sightline::WarmStart;

constexpr double kTol = 1e-8;

class DenseQpTest : public ::testing::Test {
 protected:
  void SetUp() override { asserts_at_start_ = dense_qp_test::eigen_assert_failures.load(); }
  void TearDown() override {
    EXPECT_EQ(dense_qp_test::eigen_assert_failures.load(), asserts_at_start_)
        << "an Eigen assertion fired (index out of range or forbidden heap allocation)";
  }

 private:
  int asserts_at_start_ = 0;
};

struct Qp {
  MatrixXd H, C;
  VectorXd g, lb, ub, cl, cu;
  [[nodiscard]] int n() const { return static_cast<int>(H.rows()); }
  [[nodiscard]] int m() const { return static_cast<int>(C.rows()); }
};

QpStatus prepare_and_solve(DenseQp& qp, const Qp& p) {
  const QpStatus s = qp.set_matrices(p.H, p.C);
  if (s != QpStatus::solved) return s;
  return qp.solve(p.g, p.lb, p.ub, p.cl, p.cu);
}
QpStatus solve(DenseQp& qp, const Qp& p) { return qp.solve(p.g, p.lb, p.ub, p.cl, p.cu); }
/// The same problem prepared and solved on two QPs: with H, or (factor) with H's factor U and
/// the gradient U^-1 g. A factor either QP rejects is a failure of the test (`what` says where).
std::pair<QpStatus, QpStatus> prepare_and_solve_both(DenseQp& a, DenseQp& b, const Qp& p, const MatrixXd& U,
                                                     bool factor, const std::string& what) {
  if (!factor) return {prepare_and_solve(a, p), prepare_and_solve(b, p)};
  const QpStatus sa = a.set_factored_hessian(U, p.C), sb = b.set_factored_hessian(U, p.C);
  if (sa != QpStatus::solved || sb != QpStatus::solved) {
    ADD_FAILURE() << what << ": set_factored_hessian " << to_string(sa) << ", " << to_string(sb);
    return {sa, sb};
  }
  const VectorXd ghat = U.triangularView<Eigen::Upper>().solve(p.g);
  return {a.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu), b.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu)};
}

class Rng {
 public:
  explicit Rng(unsigned seed) : gen_(seed) {}
  double normal() { return std::normal_distribution<double>(0.0, 1.0)(gen_); }
  double uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(gen_); }
  bool chance(double p) { return uniform(0.0, 1.0) < p; }
  int index(int n) { return std::uniform_int_distribution<int>(0, n - 1)(gen_); }
  MatrixXd normal(int r, int c) {
    MatrixXd a(r, c);
    for (int j = 0; j < c; ++j)
      for (int i = 0; i < r; ++i) a(i, j) = normal();
    return a;
  }
  VectorXd normal_vec(int n) { return normal(n, 1); }
  MatrixXd spd(int n) {
    const MatrixXd a = normal(n, n);
    return a * a.transpose() / n + 0.1 * MatrixXd::Identity(n, n);
  }

 private:
  std::mt19937 gen_;
};

// Feasible by construction (z_feas satisfies every constraint), with absent sides, equalities,
// and a gradient that pulls the unconstrained minimiser well outside: many constraints active.
Qp random_qp(int n, int m, unsigned seed, double p_absent = 0.2, double p_equality = 0.1) {
  Rng rng(seed);
  Qp p;
  p.H = rng.spd(n);
  p.C = rng.normal(m, n);
  const VectorXd zf = rng.normal_vec(n);
  p.lb.resize(n);
  p.ub.resize(n);
  for (int j = 0; j < n; ++j) {
    p.lb[j] = rng.chance(p_absent) ? -kInf : zf[j] - rng.uniform(0.1, 1.0);
    p.ub[j] = rng.chance(p_absent) ? kInf : zf[j] + rng.uniform(0.1, 1.0);
  }
  const VectorXd czf = p.C * zf;
  p.cl.resize(m);
  p.cu.resize(m);
  for (int i = 0; i < m; ++i) {
    if (rng.chance(p_equality)) {
      p.cl[i] = p.cu[i] = czf[i];
      continue;
    }
    p.cl[i] = rng.chance(p_absent) ? -kInf : czf[i] - rng.uniform(0.1, 2.0);
    p.cu[i] = rng.chance(p_absent) ? kInf : czf[i] + rng.uniform(0.1, 2.0);
  }
  p.g = -p.H * (zf + 3.0 * rng.normal_vec(n));
  return p;
}

struct Kkt {
  double stationarity = 0.0;     // |H z + g + y_b + C' y_r|_inf, relative
  double primal = 0.0;           // worst violation of a present bound
  double complementarity = 0.0;  // worst y+ (hi - a) or y- (a - lo), relative to |y|
  double dual_sign = 0.0;        // worst multiplier on an absent side
};

Kkt kkt(const Qp& p, const DenseQpResults& r) {
  Kkt k;
  const VectorXd res = p.H * r.z + p.g + r.y_bound + p.C.transpose() * r.y_row;
  const double scale = std::max({1.0, p.g.lpNorm<Eigen::Infinity>(),
                                 (p.H * r.z).lpNorm<Eigen::Infinity>()});
  k.stationarity = res.lpNorm<Eigen::Infinity>() / scale;
  const VectorXd cz = p.C * r.z;
  const auto one = [&k](double a, double lo, double hi, double y) {
    const bool has_lo = std::abs(lo) < kInf;
    const bool has_hi = std::abs(hi) < kInf;
    if (has_lo) k.primal = std::max(k.primal, (lo - a) / std::max(1.0, std::abs(lo)));
    if (has_hi) k.primal = std::max(k.primal, (a - hi) / std::max(1.0, std::abs(hi)));
    const double yp = std::max(y, 0.0);
    const double ym = std::max(-y, 0.0);
    if (!has_hi) k.dual_sign = std::max(k.dual_sign, yp);
    if (!has_lo) k.dual_sign = std::max(k.dual_sign, ym);
    const double weight = std::max(1.0, std::abs(y));
    if (has_hi) k.complementarity = std::max(k.complementarity, yp * std::abs(hi - a) / weight);
    if (has_lo) k.complementarity = std::max(k.complementarity, ym * std::abs(a - lo) / weight);
  };
  for (int j = 0; j < p.n(); ++j) one(r.z[j], p.lb[j], p.ub[j], r.y_bound[j]);
  for (int i = 0; i < p.m(); ++i) one(cz[i], p.cl[i], p.cu[i], r.y_row[i]);
  return k;
}

void expect_kkt(const Qp& p, const DenseQpResults& r, const std::string& what) {
  ASSERT_EQ(r.status, QpStatus::solved) << what << ": " << sightline::to_string(r.status);
  const Kkt k = kkt(p, r);
  EXPECT_LE(k.stationarity, kTol) << what;
  EXPECT_LE(k.primal, kTol) << what;
  EXPECT_LE(k.complementarity, kTol) << what;
  EXPECT_LE(k.dual_sign, kTol) << what;
  // Signs are exact, not merely within tolerance: the reported side matches the multiplier.
  const auto sides = [&](int c, double y, double lo, double hi) {
    const int side = r.active_set[c];
    if (side == 0) {
      EXPECT_EQ(y, 0.0) << what << ": inactive constraint " << c;
    } else if (lo != hi) {
      EXPECT_GE(side * y, 0.0) << what << ": constraint " << c;
    }
  };
  for (int j = 0; j < p.n(); ++j) sides(j, r.y_bound[j], p.lb[j], p.ub[j]);
  for (int i = 0; i < p.m(); ++i) sides(p.n() + i, r.y_row[i], p.cl[i], p.cu[i]);
  // The solver's own report agrees with the independent check.
  EXPECT_LE(r.dual_residual, kTol * std::max(1.0, p.g.lpNorm<Eigen::Infinity>()) * 10) << what;
  EXPECT_LE(r.primal_residual, 1e-8) << what;
  EXPECT_NEAR(r.objective, 0.5 * r.z.dot(p.H * r.z) + p.g.dot(r.z), 1e-9 * (1 + std::abs(r.objective)))
      << what;
}

int count_active(const DenseQpResults& r) { return static_cast<int>((r.active_set.array() != 0).count()); }

// A planted QP: choose z*, the active set and multipliers of the right signs, then g.
struct Planted {
  Qp qp;
  VectorXd z, y_bound, y_row;
  VectorXi active;  // expected DenseQpResults::active_set (equalities by multiplier sign)
  VectorXi weak;    // the side of each weakly active constraint (at its bound, zero multiplier)
};

Planted planted_qp(int n, int m, unsigned seed, int active_bounds, int active_rows,
                   int equality_rows = 0, int weak = 0) {
  Rng rng(seed);
  Planted pl;
  Qp& p = pl.qp;
  p.H = rng.spd(n);
  p.C = rng.normal(m, n);
  pl.z = rng.normal_vec(n);
  pl.y_bound = VectorXd::Zero(n);
  pl.y_row = VectorXd::Zero(m);
  pl.active = VectorXi::Zero(n + m);
  pl.weak = VectorXi::Zero(n + m);
  std::vector<int> bounds(static_cast<std::size_t>(n));
  std::vector<int> rows(static_cast<std::size_t>(m));
  for (int j = 0; j < n; ++j) bounds[static_cast<std::size_t>(j)] = j;
  for (int i = 0; i < m; ++i) rows[static_cast<std::size_t>(i)] = i;
  std::shuffle(bounds.begin(), bounds.end(), std::mt19937(seed + 1));
  std::shuffle(rows.begin(), rows.end(), std::mt19937(seed + 2));
  p.lb.resize(n);
  p.ub.resize(n);
  int weak_left = weak;
  for (int t = 0; t < n; ++t) {
    const int j = bounds[static_cast<std::size_t>(t)];
    const double zj = pl.z[j];
    if (t < active_bounds) {
      const int side = rng.chance(0.5) ? 1 : -1;
      const double y = weak_left-- > 0 ? 0.0 : side * rng.uniform(0.5, 2.0);
      (side > 0 ? p.ub[j] : p.lb[j]) = zj;
      (side > 0 ? p.lb[j] : p.ub[j]) = rng.chance(0.3) ? -side * kInf : zj - side * rng.uniform(0.5, 2.0);
      pl.y_bound[j] = y;
      (y == 0.0 ? pl.weak : pl.active)[j] = side;
    } else {
      p.lb[j] = rng.chance(0.3) ? -kInf : zj - rng.uniform(0.2, 1.0);
      p.ub[j] = rng.chance(0.3) ? kInf : zj + rng.uniform(0.2, 1.0);
    }
  }
  const VectorXd cz = p.C * pl.z;
  p.cl.resize(m);
  p.cu.resize(m);
  for (int t = 0; t < m; ++t) {
    const int i = rows[static_cast<std::size_t>(t)];
    if (t < equality_rows) {
      p.cl[i] = p.cu[i] = cz[i];
      pl.y_row[i] = rng.uniform(0.5, 2.0) * (rng.chance(0.5) ? 1 : -1);
      pl.active[n + i] = pl.y_row[i] > 0 ? 1 : -1;
    } else if (t < equality_rows + active_rows) {
      const int side = rng.chance(0.5) ? 1 : -1;
      const double y = weak_left-- > 0 ? 0.0 : side * rng.uniform(0.5, 2.0);
      (side > 0 ? p.cu[i] : p.cl[i]) = cz[i];
      (side > 0 ? p.cl[i] : p.cu[i]) = rng.chance(0.3) ? -side * kInf : cz[i] - side * rng.uniform(0.5, 2.0);
      pl.y_row[i] = y;
      (y == 0.0 ? pl.weak : pl.active)[n + i] = side;
    } else {
      p.cl[i] = rng.chance(0.3) ? -kInf : cz[i] - rng.uniform(0.2, 2.0);
      p.cu[i] = rng.chance(0.3) ? kInf : cz[i] + rng.uniform(0.2, 2.0);
    }
  }
  p.g = -(p.H * pl.z + pl.y_bound + p.C.transpose() * pl.y_row);
  return pl;
}

double max_abs_diff(const VectorXd& a, const VectorXd& b) { return (a - b).lpNorm<Eigen::Infinity>(); }

// ---------------------------------------------------------------------------------------------
// Random QPs: KKT conditions hold.

TEST_F(DenseQpTest, RandomQpsSatisfyKkt) {
  const std::vector<std::pair<int, int>> sizes = {{1, 0},  {1, 3},   {2, 2},   {5, 0},   {5, 12},
                                                  {10, 5}, {20, 40}, {44, 30}, {40, 200}, {80, 120}};
  int with_active = 0;
  int listed = 0;
  DenseQpSettings os;
  os.listed_form = false;
  for (const auto& [n, m] : sizes) {
    for (unsigned seed = 0; seed < 8; ++seed) {
      const Qp p = random_qp(n, m, 1000 * static_cast<unsigned>(n + m) + seed);
      const std::string what = fmt::format("n={} m={} seed={}", n, m, seed);
      DenseQp qp(n, m);
      prepare_and_solve(qp, p);
      expect_kkt(p, qp.results(), what);
      if (count_active(qp.results()) > 0) ++with_active;
      // The orthogonal form alone solves the same QP: the two forms agree to rounding.
      DenseQp orth(n, m, os);
      prepare_and_solve(orth, p);
      expect_kkt(p, orth.results(), what + " orthogonal");
      const double scale = std::max(1.0, orth.results().z.lpNorm<Eigen::Infinity>());
      EXPECT_LE(max_abs_diff(qp.results().z, orth.results().z), 1e-8 * scale) << what;
      EXPECT_EQ(qp.results().active_set.cwiseAbs(), orth.results().active_set.cwiseAbs()) << what;
      if (qp.results().iterations > 0 && !qp.results().orthogonal_form) ++listed;
      if (orth.results().iterations > 0) {
        EXPECT_TRUE(orth.results().orthogonal_form) << what;
      }
    }
  }
  EXPECT_GT(with_active, 70);  // the generator does exercise the constraints
  EXPECT_GT(listed, 50);       // and most solves with steps ran in the listed form
}

TEST_F(DenseQpTest, AbsentSidesAsInfinityOrBeyondKInf) {
  // +-kInf, beyond it, and IEEE infinity are all "no bound": the unconstrained minimiser.
  const int n = 6;
  const Qp base = random_qp(n, 4, 7);
  for (double big : {kInf, 10 * kInf, std::numeric_limits<double>::infinity()}) {
    Qp p = base;
    p.lb.setConstant(-big);
    p.ub.setConstant(big);
    p.cl.setConstant(-big);
    p.cu.setConstant(big);
    DenseQp qp(n, 4);
    ASSERT_EQ(prepare_and_solve(qp, p), QpStatus::solved);
    const VectorXd expected = -p.H.llt().solve(p.g);
    EXPECT_LE(max_abs_diff(qp.results().z, expected), 1e-10);
    EXPECT_EQ(count_active(qp.results()), 0);
    EXPECT_EQ(qp.results().y_bound.norm() + qp.results().y_row.norm(), 0.0);
  }
}

// ---------------------------------------------------------------------------------------------
// Planted solutions are recovered (unique: strict complementarity, independent active normals).

TEST_F(DenseQpTest, RecoversPlantedSolution) {
  struct Case {
    int n, m, bounds, rows, equalities;
  };
  const std::vector<Case> cases = {{1, 0, 1, 0, 0},  {3, 2, 1, 1, 0},   {8, 6, 3, 2, 1},
                                   {20, 15, 6, 6, 2}, {44, 30, 10, 12, 4}, {60, 100, 20, 25, 5},
                                   {30, 10, 0, 0, 10}, {30, 30, 30, 0, 0}};
  for (const Case& c : cases) {
    for (unsigned seed = 0; seed < 5; ++seed) {
      const Planted pl = planted_qp(c.n, c.m, 77 * seed + static_cast<unsigned>(c.n), c.bounds,
                                    c.rows, c.equalities);
      DenseQp qp(c.n, c.m);
      prepare_and_solve(qp, pl.qp);
      const DenseQpResults& r = qp.results();
      const std::string what = fmt::format("n={} m={} seed={}", c.n, c.m, seed);
      expect_kkt(pl.qp, r, what);
      EXPECT_LE(max_abs_diff(r.z, pl.z), 1e-8) << what;
      EXPECT_LE(max_abs_diff(r.y_bound, pl.y_bound), 1e-7) << what;
      EXPECT_LE(max_abs_diff(r.y_row, pl.y_row), 1e-7) << what;
      EXPECT_EQ(r.active_set, pl.active) << what;
    }
  }
}

TEST_F(DenseQpTest, RowsFullyDetermineZ) {
  // n independent equality rows: z = C^-1 c whatever the objective.
  const int n = 12;
  Rng rng(3);
  Qp p;
  p.H = rng.spd(n);
  p.C = rng.normal(n, n);
  p.g = rng.normal_vec(n);
  p.lb = VectorXd::Constant(n, -kInf);
  p.ub = VectorXd::Constant(n, kInf);
  const VectorXd zstar = rng.normal_vec(n);
  p.cl = p.cu = p.C * zstar;
  DenseQp qp(n, n);
  prepare_and_solve(qp, p);
  expect_kkt(p, qp.results(), "square equality system");
  EXPECT_LE(max_abs_diff(qp.results().z, zstar), 1e-9);
}

// ---------------------------------------------------------------------------------------------
// Degenerate cases.

TEST_F(DenseQpTest, RedundantRowsShareTheMultiplier) {
  Planted pl = planted_qp(15, 10, 11, 4, 5);
  Qp& p = pl.qp;
  // Append a copy of every active row: same normal, same bounds, both active at z*.
  std::vector<int> dup;
  for (int i = 0; i < p.m(); ++i)
    if (pl.y_row[i] != 0.0) dup.push_back(i);
  ASSERT_FALSE(dup.empty());
  const int m0 = p.m();
  const int m = m0 + static_cast<int>(dup.size());
  p.C.conservativeResize(m, Eigen::NoChange);
  p.cl.conservativeResize(m);
  p.cu.conservativeResize(m);
  for (std::size_t t = 0; t < dup.size(); ++t) {
    const int i = m0 + static_cast<int>(t);
    p.C.row(i) = p.C.row(dup[t]);
    p.cl[i] = p.cl[dup[t]];
    p.cu[i] = p.cu[dup[t]];
  }
  DenseQp qp(p.n(), m);
  prepare_and_solve(qp, p);
  const DenseQpResults& r = qp.results();
  expect_kkt(p, r, "duplicated active rows");
  EXPECT_LE(max_abs_diff(r.z, pl.z), 1e-8);
  for (std::size_t t = 0; t < dup.size(); ++t)
    EXPECT_NEAR(r.y_row[dup[t]] + r.y_row[m0 + static_cast<int>(t)], pl.y_row[dup[t]], 1e-7);
}

TEST_F(DenseQpTest, LinearlyDependentActiveConstraints) {
  // More active constraints than variables: rows that are combinations of active bounds and
  // rows, with bounds that make them active at z* as well.
  for (unsigned seed = 0; seed < 5; ++seed) {
    const int n = 10;
    Planted pl = planted_qp(n, 6, 200 + seed, 6, 4);  // n active constraints already
    Qp& p = pl.qp;
    Rng rng(seed);
    const int extra = 5;
    const int m0 = p.m();
    p.C.conservativeResize(m0 + extra, Eigen::NoChange);
    p.cl.conservativeResize(m0 + extra);
    p.cu.conservativeResize(m0 + extra);
    for (int e = 0; e < extra; ++e) {
      // A positive combination of active "upper" normals (and negated "lower" ones) is an
      // upper-active row too; its bound is its value at z*.
      Eigen::RowVectorXd row = Eigen::RowVectorXd::Zero(n);
      for (int k = 0; k < n + m0; ++k) {
        if (pl.active[k] == 0) continue;
        const double w = rng.uniform(0.0, 1.0) * pl.active[k];
        if (k < n)
          row[k] += w;
        else
          row += w * p.C.row(k - n);
      }
      p.C.row(m0 + e) = row;
      p.cu[m0 + e] = row.dot(pl.z);
      p.cl[m0 + e] = -kInf;
    }
    DenseQp qp(n, m0 + extra);
    prepare_and_solve(qp, p);
    expect_kkt(p, qp.results(), fmt::format("dependent seed={}", seed));
    EXPECT_LE(max_abs_diff(qp.results().z, pl.z), 1e-8);
  }
}

// The dual steps run on the listed normals V = L^-1 N and chol(V'V) while the set is well
// conditioned, and on J = L^-T Q from the first normal that is nearly in the active span.
TEST_F(DenseQpTest, WellConditionedSetsSolveInTheListedForm) {
  int listed = 0;
  for (unsigned seed = 0; seed < 8; ++seed) {
    const Planted pl = planted_qp(30, 20, 1700 + seed, 8, 6);
    DenseQp qp(30, 20);
    ASSERT_EQ(prepare_and_solve(qp, pl.qp), QpStatus::solved);
    expect_kkt(pl.qp, qp.results(), fmt::format("listed seed={}", seed));
    EXPECT_LE(max_abs_diff(qp.results().z, pl.z), 1e-8) << seed;
    EXPECT_EQ(qp.results().active_set, pl.active) << seed;
    EXPECT_GT(qp.results().iterations, 0) << seed;
    if (!qp.results().orthogonal_form) ++listed;
  }
  EXPECT_GE(listed, 6);  // random normals: few steps ever meet a nearly dependent one
}

TEST_F(DenseQpTest, NearlyParallelRowsHandOverToTheOrthogonalForm) {
  int handed_over = 0;
  for (unsigned seed = 0; seed < 6; ++seed) {
    Planted pl = planted_qp(20, 10, 1800 + seed, 4, 4);
    Qp& p = pl.qp;
    // Twins of the active rows, 1e-6 apart in direction and active at z* as well (zero
    // multiplier): once a row is in the set, its twin is violated by about 1e-6 and has a
    // part outside the active span of that order, far below kListedFreePart.
    Rng rng(1900 + seed);
    const int m0 = p.m();
    std::vector<int> twins;
    for (int i = 0; i < m0; ++i)
      if (pl.active[p.n() + i] != 0) twins.push_back(i);
    const int extra = static_cast<int>(twins.size());
    p.C.conservativeResize(m0 + extra, Eigen::NoChange);
    p.cl.conservativeResize(m0 + extra);
    p.cu.conservativeResize(m0 + extra);
    for (int e = 0; e < extra; ++e) {
      const int i = twins[static_cast<std::size_t>(e)];
      p.C.row(m0 + e) = p.C.row(i) + 1e-6 * p.C.row(i).norm() * rng.normal_vec(p.n()).transpose();
      const double at = p.C.row(m0 + e).dot(pl.z);
      p.cl[m0 + e] = pl.active[p.n() + i] < 0 ? at : -kInf;
      p.cu[m0 + e] = pl.active[p.n() + i] > 0 ? at : kInf;
    }
    DenseQp qp(p.n(), p.m());
    ASSERT_EQ(prepare_and_solve(qp, p), QpStatus::solved) << seed;
    expect_kkt(p, qp.results(), fmt::format("twins seed={}", seed));
    // z along the twins' difference is fixed only to primal_tolerance / 1e-6: 1e-3 (the J form
    // alone gives the same z here).
    EXPECT_LE(max_abs_diff(qp.results().z, pl.z), 1e-3) << seed;
    if (qp.results().orthogonal_form) ++handed_over;
  }
  EXPECT_GE(handed_over, 2);
}

TEST_F(DenseQpTest, WeaklyActiveConstraints) {
  for (unsigned seed = 0; seed < 5; ++seed) {
    const Planted pl = planted_qp(20, 12, 300 + seed, 5, 5, 1, /*weak=*/3);
    DenseQp qp(20, 12);
    prepare_and_solve(qp, pl.qp);
    expect_kkt(pl.qp, qp.results(), fmt::format("weak seed={}", seed));
    EXPECT_LE(max_abs_diff(qp.results().z, pl.z), 1e-8);
    // From its own solution it must not move.
    solve(qp, pl.qp);
    EXPECT_EQ(qp.results().active_set_changes, 0);
    EXPECT_EQ(qp.results().iterations, 0);
    // Nor from a given set that holds the weakly active constraints too: their multipliers
    // come out as rounding-level zeros of either sign and must stay, reported as exact zeros.
    const VectorXi with_weak = pl.active + pl.weak;
    ASSERT_GT((pl.weak.array() != 0).count(), 0);
    ASSERT_EQ(qp.set_warm_start(with_weak), QpStatus::solved);
    solve(qp, pl.qp);
    expect_kkt(pl.qp, qp.results(), fmt::format("weak in the given set, seed={}", seed));
    EXPECT_EQ(qp.results().active_set_changes, 0);
    EXPECT_EQ(qp.results().active_set, with_weak);
    EXPECT_LE(max_abs_diff(qp.results().z, pl.z), 1e-8);
  }
}

TEST_F(DenseQpTest, EqualityRowsAndFixedVariables) {
  for (unsigned seed = 0; seed < 5; ++seed) {
    Planted pl = planted_qp(16, 10, 400 + seed, 3, 2, 4);
    Qp& p = pl.qp;
    // Fix two inactive variables at z* too (lb == ub): an equality bound.
    int fixed = 0;
    for (int j = 0; j < p.n() && fixed < 2; ++j) {
      if (pl.active[j] != 0) continue;
      p.lb[j] = p.ub[j] = pl.z[j];
      ++fixed;
    }
    DenseQp qp(p.n(), p.m());
    prepare_and_solve(qp, p);
    const DenseQpResults& r = qp.results();
    expect_kkt(p, r, fmt::format("equalities seed={}", seed));
    EXPECT_LE(max_abs_diff(r.z, pl.z), 1e-8);
    for (int i = 0; i < p.m(); ++i) {
      if (p.cl[i] == p.cu[i]) {
        EXPECT_NE(r.active_set[p.n() + i], 0);
      }
    }
  }
}

TEST_F(DenseQpTest, ConsistentDependentEqualities) {
  // c'z = 1 twice and 2c'z = 2: redundant but consistent.
  const int n = 4;
  Rng rng(5);
  Qp p;
  p.H = rng.spd(n);
  p.g = rng.normal_vec(n);
  const Eigen::RowVectorXd c = rng.normal(1, n);
  p.C.resize(3, n);
  p.C << c, c, 2 * c;
  p.cl = p.cu = VectorXd::Constant(3, 1.0);
  p.cl[2] = p.cu[2] = 2.0;
  p.lb = VectorXd::Constant(n, -kInf);
  p.ub = VectorXd::Constant(n, kInf);
  DenseQp qp(n, 3);
  prepare_and_solve(qp, p);
  expect_kkt(p, qp.results(), "dependent equalities");
  EXPECT_NEAR(c.dot(qp.results().z), 1.0, 1e-10);
}

TEST_F(DenseQpTest, EqualitiesEnterBeforeAnyDualStep) {
  // With independent equalities only, the start already is the solution: no dual step.
  const int n = 10;
  const int m = 6;
  Rng rng(21);
  Qp p;
  p.H = rng.spd(n);
  p.C = rng.normal(m, n);
  p.g = rng.normal_vec(n);
  p.cl = p.cu = rng.normal_vec(m);
  p.lb = VectorXd::Constant(n, -kInf);
  p.ub = VectorXd::Constant(n, kInf);
  DenseQp qp(n, m);
  prepare_and_solve(qp, p);
  expect_kkt(p, qp.results(), "equalities only");
  EXPECT_EQ(qp.results().iterations, 0);
  EXPECT_EQ(qp.results().active_set_changes, m);
}

TEST_F(DenseQpTest, EqualitiesAreNeverDropped) {
  // min 1/2 |z - (2, 2)|^2  s.t.  z0 + z1 = 0,  z0 >= 1. After the equality enters, its
  // multiplier is negative and the bound's dual direction would release it at once; an
  // equality must stay, so the bound enters in one step and z = (1, -1).
  Qp p;
  p.H = MatrixXd::Identity(2, 2);
  p.g = VectorXd::Constant(2, -2.0);
  p.C = MatrixXd::Ones(1, 2);
  p.cl = p.cu = VectorXd::Zero(1);
  p.lb = VectorXd{{1.0, -kInf}};
  p.ub = VectorXd::Constant(2, kInf);
  DenseQp qp(2, 1);
  prepare_and_solve(qp, p);
  expect_kkt(p, qp.results(), "equality kept");
  EXPECT_LE(max_abs_diff(qp.results().z, VectorXd{{1.0, -1.0}}), 1e-14);
  EXPECT_EQ(qp.results().iterations, 1);
  EXPECT_EQ(qp.results().active_set_changes, 2);
}

TEST_F(DenseQpTest, BoundAndRowOnTheSameVariable) {
  const int n = 5;
  Rng rng(6);
  Qp p;
  p.H = rng.spd(n);
  p.g = -p.H * VectorXd::Constant(n, 10.0);  // pulls every z_j up to 10
  p.lb = VectorXd::Constant(n, -kInf);
  p.ub = VectorXd::Constant(n, kInf);
  p.ub[0] = 1.0;
  p.ub[1] = 1.0;
  p.C = MatrixXd::Zero(3, n);
  p.C(0, 0) = 1.0;  // z0 <= 1, exactly the bound
  p.C(1, 1) = 2.0;  // 2 z1 <= 1, tighter than the bound
  p.C(2, 0) = 3.0;  // 3 z0 <= 3, the bound again, scaled
  p.cl = VectorXd::Constant(3, -kInf);
  p.cu = VectorXd(3);
  p.cu << 1.0, 1.0, 3.0;
  DenseQp qp(n, 3);
  prepare_and_solve(qp, p);
  const DenseQpResults& r = qp.results();
  expect_kkt(p, r, "bound and row on one variable");
  EXPECT_NEAR(r.z[0], 1.0, 1e-12);
  EXPECT_NEAR(r.z[1], 0.5, 1e-12);
  EXPECT_EQ(r.y_bound[1], 0.0);  // the looser bound on z1 is inactive
}

TEST_F(DenseQpTest, IllConditionedHessianAndBadlyScaledRows) {
  // cond(H) up to 1e8 and row norms spread over three decades, with equality rows.
  for (double cond : {1e4, 1e8}) {
    for (unsigned seed = 0; seed < 4; ++seed) {
      const int n = 44;
      const int m = 60;
      Rng rng(1300 + seed);
      const MatrixXd q = rng.normal(n, n).householderQr().householderQ();
      VectorXd ev(n);
      for (int i = 0; i < n; ++i) ev[i] = std::pow(cond, -static_cast<double>(i) / (n - 1));
      Qp p;
      p.H = q * ev.asDiagonal() * q.transpose();
      p.H = (0.5 * (p.H + p.H.transpose())).eval();
      p.C = rng.normal(m, n);
      for (int i = 0; i < m; ++i) p.C.row(i) *= std::pow(10.0, rng.uniform(-1.0, 2.0));
      const VectorXd zf = rng.normal_vec(n);
      p.lb = zf - VectorXd::Constant(n, 0.5);
      p.ub = zf + VectorXd::Constant(n, 0.5);
      const VectorXd czf = p.C * zf;
      p.cl.resize(m);
      p.cu.resize(m);
      for (int i = 0; i < m; ++i) {
        const double width = i % 7 == 0 ? 0.0 : p.C.row(i).norm() * rng.uniform(0.1, 1.0);
        p.cl[i] = czf[i] - width;
        p.cu[i] = czf[i] + width;
      }
      p.g = -p.H * (zf + 3.0 * rng.normal_vec(n)) + rng.normal_vec(n);
      DenseQp qp(n, m);
      prepare_and_solve(qp, p);
      expect_kkt(p, qp.results(), fmt::format("cond={:g} seed={}", cond, seed));
    }
  }
}

TEST_F(DenseQpTest, WithoutRows) {
  for (unsigned seed = 0; seed < 10; ++seed) {
    const Qp p = random_qp(12, 0, 500 + seed);
    DenseQp qp(12, 0);
    prepare_and_solve(qp, p);
    expect_kkt(p, qp.results(), fmt::format("m=0 seed={}", seed));
  }
}

TEST_F(DenseQpTest, ScalarQpIsTheClampedMinimiser) {
  // n = 1: z = clamp(-g/h, lo, hi) with [lo, hi] the intersection of the bound and the rows.
  constexpr double inf = std::numeric_limits<double>::infinity();
  Rng rng(8);
  for (int t = 0; t < 200; ++t) {
    const int m = t % 3;
    Qp p;
    p.H = MatrixXd::Constant(1, 1, rng.uniform(0.1, 10.0));
    p.g = VectorXd::Constant(1, 5 * rng.normal());
    p.lb = VectorXd::Constant(1, rng.chance(0.3) ? -kInf : rng.uniform(-2.0, 0.0));
    p.ub = VectorXd::Constant(1, rng.chance(0.3) ? kInf : rng.uniform(0.0, 2.0));
    double lo = p.lb[0] > -kInf ? p.lb[0] : -inf;
    double hi = p.ub[0] < kInf ? p.ub[0] : inf;
    p.C.resize(m, 1);
    p.cl.resize(m);
    p.cu.resize(m);
    for (int i = 0; i < m; ++i) {
      // The row c z in [cl, cu] is z in [zlo, zhi]; every interval contains 0.
      const double zlo = rng.chance(0.3) ? -inf : rng.uniform(-1.5, 0.0);
      const double zhi = rng.chance(0.3) ? inf : rng.uniform(0.0, 1.5);
      const double c = rng.uniform(0.5, 2.0) * (rng.chance(0.5) ? 1 : -1);
      p.C(i, 0) = c;
      p.cl[i] = c > 0 ? (std::isfinite(zlo) ? c * zlo : -kInf) : (std::isfinite(zhi) ? c * zhi : -kInf);
      p.cu[i] = c > 0 ? (std::isfinite(zhi) ? c * zhi : kInf) : (std::isfinite(zlo) ? c * zlo : kInf);
      lo = std::max(lo, zlo);
      hi = std::min(hi, zhi);
    }
    DenseQp qp(1, m);
    prepare_and_solve(qp, p);
    ASSERT_EQ(qp.results().status, QpStatus::solved) << t;
    const double expected = std::clamp(-p.g[0] / p.H(0, 0), lo, hi);
    EXPECT_NEAR(qp.results().z[0], expected, 1e-12 * (1 + std::abs(expected))) << t;
    expect_kkt(p, qp.results(), fmt::format("n=1 case {}", t));
  }
}

// ---------------------------------------------------------------------------------------------
// Infeasible, not convex, iteration cap.

TEST_F(DenseQpTest, ContradictingRowsArePrimalInfeasible) {
  const int n = 6;
  Rng rng(9);
  const MatrixXd H = rng.spd(n);
  const VectorXd g = rng.normal_vec(n);
  const VectorXd lb = VectorXd::Constant(n, -kInf);
  const VectorXd ub = VectorXd::Constant(n, kInf);
  const Eigen::RowVectorXd c = rng.normal(1, n);
  {  // c'z >= 1 and c'z <= 0 as two rows
    MatrixXd C(2, n);
    C << c, c;
    DenseQp qp(n, 2);
    ASSERT_EQ(qp.set_matrices(H, C), QpStatus::solved);
    EXPECT_EQ(qp.solve(g, lb, ub, VectorXd{{1.0, -kInf}}, VectorXd{{kInf, 0.0}}),
              QpStatus::primal_infeasible);
  }
  {  // c'z = 1 and 2 c'z = 3: dependent, inconsistent equalities
    MatrixXd C(2, n);
    C << c, 2 * c;
    DenseQp qp(n, 2);
    ASSERT_EQ(qp.set_matrices(H, C), QpStatus::solved);
    EXPECT_EQ(qp.solve(g, lb, ub, VectorXd{{1.0, 3.0}}, VectorXd{{1.0, 3.0}}),
              QpStatus::primal_infeasible);
  }
  {  // z0 <= 0, z1 <= 1, z0 + z1 >= 5: bounds against a row
    MatrixXd C = MatrixXd::Zero(1, n);
    C(0, 0) = C(0, 1) = 1.0;
    VectorXd ub2 = ub;
    ub2[0] = 0.0;
    ub2[1] = 1.0;
    DenseQp qp(n, 1);
    ASSERT_EQ(qp.set_matrices(H, C), QpStatus::solved);
    EXPECT_EQ(qp.solve(g, lb, ub2, VectorXd{{5.0}}, VectorXd{{kInf}}), QpStatus::primal_infeasible);
  }
}

TEST_F(DenseQpTest, RandomFarkasInfeasibleQps) {
  // a_i'z >= 1 for random a_i, and -(sum a_i)'z >= 1: summing gives 0 >= k + 1.
  for (unsigned seed = 0; seed < 10; ++seed) {
    Rng rng(600 + seed);
    const int n = 8 + static_cast<int>(seed);
    const int k = 3 + static_cast<int>(seed % 4);
    Qp p;
    p.H = rng.spd(n);
    p.g = rng.normal_vec(n);
    p.lb = VectorXd::Constant(n, -kInf);
    p.ub = VectorXd::Constant(n, kInf);
    p.C.resize(k + 1, n);
    p.C.topRows(k) = rng.normal(k, n);
    p.C.row(k) = -p.C.topRows(k).colwise().sum();
    p.cl = VectorXd::Ones(k + 1);
    p.cu = VectorXd::Constant(k + 1, kInf);
    DenseQp qp(n, k + 1);
    EXPECT_EQ(prepare_and_solve(qp, p), QpStatus::primal_infeasible) << seed;
    EXPECT_EQ(qp.results().status, QpStatus::primal_infeasible);
    // The solver recovers: the same matrices with a feasible right-hand side solve.
    p.cl.setConstant(-1.0);
    EXPECT_EQ(solve(qp, p), QpStatus::solved) << seed;
    expect_kkt(p, qp.results(), fmt::format("after infeasible seed={}", seed));
  }
}

TEST_F(DenseQpTest, CrossedBoundsArePrimalInfeasible) {
  Qp p = random_qp(5, 3, 10, 0.0, 0.0);
  DenseQp qp(5, 3);
  ASSERT_EQ(prepare_and_solve(qp, p), QpStatus::solved);
  Qp q = p;
  q.lb[2] = q.ub[2] + 1e-6;
  EXPECT_EQ(solve(qp, q), QpStatus::primal_infeasible);
  q = p;
  q.cl[1] = q.cu[1] + 1.0;
  EXPECT_EQ(solve(qp, q), QpStatus::primal_infeasible);
  // An absent side never crosses: lb = +kInf means "no lower bound".
  q = p;
  q.lb[0] = kInf;
  EXPECT_EQ(solve(qp, q), QpStatus::solved);
  EXPECT_EQ(solve(qp, p), QpStatus::solved);
  expect_kkt(p, qp.results(), "after crossed bounds");
}

TEST_F(DenseQpTest, NonConvexHessianIsRejected) {
  const int n = 6;
  Rng rng(12);
  const MatrixXd C = rng.normal(2, n);
  MatrixXd indefinite = rng.spd(n);
  indefinite(3, 3) = -1.0;
  const MatrixXd a = rng.normal(n, n - 2);
  const MatrixXd singular = a * a.transpose();  // PSD, rank n - 2
  const MatrixXd negative = -rng.spd(n);
  VectorXd diag = VectorXd::Ones(n);
  diag[n - 1] = 1e-14;  // positive definite, but the pivot ratio is below pivot_tolerance
  const MatrixXd nearly_singular = diag.asDiagonal();
  for (const MatrixXd* H :
       std::vector<const MatrixXd*>{&indefinite, &singular, &negative, &nearly_singular}) {
    DenseQp qp(n, 2);
    EXPECT_EQ(qp.set_matrices(*H, C), QpStatus::not_convex);
    const VectorXd inf = VectorXd::Constant(n, kInf);
    EXPECT_EQ(qp.solve(VectorXd::Ones(n), -inf, inf, VectorXd::Zero(2), VectorXd::Ones(2)),
              QpStatus::not_convex);
    EXPECT_EQ(qp.results().status, QpStatus::not_convex);
    // A convex H afterwards is accepted.
    EXPECT_EQ(qp.set_matrices(rng.spd(n), C), QpStatus::solved);
    EXPECT_EQ(qp.solve(VectorXd::Ones(n), -inf, inf, VectorXd::Zero(2), VectorXd::Ones(2)),
              QpStatus::solved);
  }
}

TEST_F(DenseQpTest, IterationCapIsReported) {
  const Planted pl = planted_qp(20, 10, 13, 6, 4);
  DenseQp uncapped(20, 10);
  ASSERT_EQ(prepare_and_solve(uncapped, pl.qp), QpStatus::solved);
  ASSERT_GT(uncapped.results().iterations, 2);
  DenseQpSettings s;
  s.max_iterations = 2;
  DenseQp capped(20, 10, s);
  EXPECT_EQ(prepare_and_solve(capped, pl.qp), QpStatus::max_iterations);
  EXPECT_EQ(capped.results().status, QpStatus::max_iterations);
  EXPECT_EQ(capped.results().iterations, 2);
  EXPECT_GT(capped.results().primal_residual, 1e-6);
  // Continuing from where the cap stopped (previous mode) eventually solves.
  int solves = 1;
  while (solve(capped, pl.qp) == QpStatus::max_iterations && solves < 50) ++solves;
  EXPECT_EQ(capped.results().status, QpStatus::solved);
  EXPECT_LE(max_abs_diff(capped.results().z, pl.z), 1e-8);
}

// ---------------------------------------------------------------------------------------------
// Warm start.

TEST_F(DenseQpTest, WarmStartFromTheSolutionTakesNoSteps) {
  for (unsigned seed = 0; seed < 6; ++seed) {
    const Qp p = random_qp(44, 30, 700 + seed);
    DenseQp qp(44, 30);
    prepare_and_solve(qp, p);
    const DenseQpResults first = qp.results();
    ASSERT_EQ(first.status, QpStatus::solved);
    ASSERT_GT(first.iterations, 0);
    ASSERT_GT(count_active(first), 0);

    // Feedback only: the same factorisation, so the same numbers, bit for bit.
    ASSERT_EQ(solve(qp, p), QpStatus::solved);
    EXPECT_EQ(qp.results().active_set_changes, 0) << seed;
    EXPECT_EQ(qp.results().iterations, 0) << seed;
    EXPECT_EQ(qp.results().z, first.z) << seed;
    EXPECT_EQ(qp.results().y_bound, first.y_bound) << seed;
    EXPECT_EQ(qp.results().y_row, first.y_row) << seed;
    EXPECT_EQ(qp.results().active_set, first.active_set) << seed;

    // Preparation again with the same matrices refactorises the set: same result to rounding.
    ASSERT_EQ(prepare_and_solve(qp, p), QpStatus::solved);
    EXPECT_EQ(qp.results().active_set_changes, 0) << seed;
    EXPECT_EQ(qp.results().iterations, 0) << seed;
    EXPECT_LE(max_abs_diff(qp.results().z, first.z), 1e-12) << seed;
    EXPECT_EQ(qp.results().active_set, first.active_set) << seed;

    // A fresh solver given the active set, before or after its matrices.
    DenseQp given(44, 30);
    ASSERT_EQ(given.set_warm_start(first.active_set), QpStatus::solved);
    ASSERT_EQ(prepare_and_solve(given, p), QpStatus::solved);
    EXPECT_EQ(given.results().active_set_changes, 0) << seed;
    EXPECT_LE(max_abs_diff(given.results().z, first.z), 1e-12) << seed;
    DenseQp given_late(44, 30);
    ASSERT_EQ(given_late.set_matrices(p.H, p.C), QpStatus::solved);
    ASSERT_EQ(given_late.set_warm_start(first.active_set), QpStatus::solved);
    ASSERT_EQ(solve(given_late, p), QpStatus::solved);
    EXPECT_EQ(given_late.results().active_set_changes, 0) << seed;
    EXPECT_EQ(given_late.settings().warm_start, WarmStart::given);
  }
}

TEST_F(DenseQpTest, GivenModeStartsFromTheGivenSetEverySolve) {
  const Qp a = random_qp(30, 20, 31);
  Qp b = a;  // another gradient, another solution
  b.g = -a.H * (3.0 * Rng(32).normal_vec(30));
  DenseQp ref(30, 20);
  prepare_and_solve(ref, a);
  ASSERT_EQ(ref.results().status, QpStatus::solved);

  DenseQp qp(30, 20);
  ASSERT_EQ(qp.set_matrices(a.H, a.C), QpStatus::solved);
  ASSERT_EQ(qp.set_warm_start(ref.results().active_set), QpStatus::solved);
  ASSERT_EQ(solve(qp, b), QpStatus::solved);
  ASSERT_GT(qp.results().active_set_changes, 0);
  ASSERT_EQ(solve(qp, a), QpStatus::solved);  // back to a: from the given set, not b's
  EXPECT_EQ(qp.results().active_set_changes, 0);
  EXPECT_LE(max_abs_diff(qp.results().z, ref.results().z), 1e-12);
}

TEST_F(DenseQpTest, WarmStartFromANearbyQpIsCheaperThanCold) {
  long warm_total = 0;
  long cold_total = 0;
  for (unsigned seed = 0; seed < 8; ++seed) {
    const Qp a = random_qp(44, 30, 800 + seed);
    Qp b = a;
    Rng rng(900 + seed);
    b.g += 1e-2 * a.g.norm() / std::sqrt(44.0) * rng.normal_vec(44);
    const MatrixXd dh = 1e-3 * rng.normal(44, 44);
    b.H += dh + dh.transpose();
    b.C += 1e-3 * rng.normal(30, 44);

    DenseQp warm(44, 30);
    prepare_and_solve(warm, a);
    ASSERT_EQ(warm.results().status, QpStatus::solved);
    prepare_and_solve(warm, b);
    expect_kkt(b, warm.results(), fmt::format("warm seed={}", seed));

    DenseQpSettings cs;
    cs.warm_start = WarmStart::cold;
    DenseQp cold(44, 30, cs);
    prepare_and_solve(cold, b);
    expect_kkt(b, cold.results(), fmt::format("cold seed={}", seed));
    EXPECT_LE(max_abs_diff(warm.results().z, cold.results().z), 1e-8);
    EXPECT_LT(warm.results().iterations, cold.results().iterations) << seed;
    EXPECT_LT(warm.results().active_set_changes, cold.results().active_set_changes) << seed;
    warm_total += warm.results().iterations;
    cold_total += cold.results().iterations;
  }
  EXPECT_LT(2 * warm_total, cold_total);
}

TEST_F(DenseQpTest, ColdModeAndResetForgetTheActiveSet) {
  const Qp p = random_qp(30, 20, 14);
  DenseQp qp(30, 20);
  prepare_and_solve(qp, p);
  const int cold_iterations = qp.results().iterations;
  ASSERT_GT(cold_iterations, 0);

  qp.set_warm_start(WarmStart::cold);
  solve(qp, p);
  EXPECT_EQ(qp.results().iterations, cold_iterations);
  prepare_and_solve(qp, p);
  EXPECT_EQ(qp.results().iterations, cold_iterations);

  qp.set_warm_start(WarmStart::previous);
  solve(qp, p);
  EXPECT_EQ(qp.results().iterations, 0);
  qp.reset();
  EXPECT_EQ(qp.working_set_size(), 0);
  solve(qp, p);
  EXPECT_EQ(qp.results().iterations, cold_iterations);
  expect_kkt(p, qp.results(), "after reset");
}

TEST_F(DenseQpTest, WarmStartSurvivesChangedBoundsAndWrongGuesses) {
  for (unsigned seed = 0; seed < 6; ++seed) {
    Qp p = random_qp(25, 15, 1100 + seed, 0.0, 0.1);
    DenseQp qp(25, 15);
    prepare_and_solve(qp, p);
    ASSERT_EQ(qp.results().status, QpStatus::solved);
    const VectorXi active = qp.results().active_set;
    // Remove the sides the solution sits on: the warm set now names absent sides.
    for (int j = 0; j < 25; ++j) {
      if (active[j] > 0) p.ub[j] = kInf;
      if (active[j] < 0) p.lb[j] = -kInf;
    }
    for (int i = 0; i < 15; ++i) {
      if (p.cl[i] == p.cu[i]) continue;
      if (active[25 + i] > 0) p.cu[i] = kInf;
      if (active[25 + i] < 0) p.cl[i] = -kInf;
    }
    solve(qp, p);
    expect_kkt(p, qp.results(), fmt::format("sides removed seed={}", seed));

    // A random guess, including sides that are wrong and normals that are dependent.
    Rng rng(seed);
    VectorXi guess(40);
    for (int k = 0; k < 40; ++k) guess[k] = rng.index(3) - 1;
    ASSERT_EQ(qp.set_warm_start(guess), QpStatus::solved);
    solve(qp, p);
    expect_kkt(p, qp.results(), fmt::format("random guess seed={}", seed));
  }
}

// set_matrices() prepares the warm-start check of the listed set (V = L^-1 N and the Cholesky
// factor of V'V); solve() reuses it for every gradient until the set or the matrices change.
// Several feedbacks per preparation, one with a side of the set removed, must each give what a
// cold solve of the same QP gives.
TEST_F(DenseQpTest, PreparedWarmStartCheckServesEveryFeedback) {
  int checked_without_steps = 0;
  for (unsigned seed = 0; seed < 6; ++seed) {
    const Qp a = random_qp(44, 30, 1300 + seed);
    DenseQp qp(44, 30);
    ASSERT_EQ(prepare_and_solve(qp, a), QpStatus::solved);
    Qp b = a;  // the next preparation: nearby matrices
    Rng rng(1400 + seed);
    const MatrixXd dh = 1e-3 * rng.normal(44, 44);
    b.H += dh + dh.transpose();
    b.C += 1e-3 * rng.normal(30, 44);
    ASSERT_EQ(qp.set_matrices(b.H, b.C), QpStatus::solved);
    DenseQpSettings cs;
    cs.warm_start = WarmStart::cold;
    DenseQp cold(44, 30, cs);
    ASSERT_EQ(cold.set_matrices(b.H, b.C), QpStatus::solved);
    for (int f = 0; f < 4; ++f) {
      Qp c = b;
      c.g += (f == 0 ? 0.0 : 1e-4) * a.g.norm() * rng.normal_vec(44);
      if (f == 3) {  // a side of the current set disappears: the check is rebuilt for the rest
        const VectorXi& act = qp.results().active_set;
        for (int j = 0; j < 44; ++j) {
          if (act[j] > 0) c.ub[j] = kInf;
          if (act[j] < 0) c.lb[j] = -kInf;
          if (act[j] != 0) break;
        }
      }
      ASSERT_EQ(solve(qp, c), QpStatus::solved) << seed << " " << f;
      const DenseQpResults warm = qp.results();
      if (warm.iterations == 0 && warm.active_set_changes == 0) ++checked_without_steps;
      ASSERT_EQ(solve(cold, c), QpStatus::solved) << seed << " " << f;
      expect_kkt(c, warm, fmt::format("seed={} feedback={}", seed, f));
      EXPECT_LE(max_abs_diff(warm.z, cold.results().z), 1e-8) << seed << " " << f;
      EXPECT_EQ(warm.active_set.cwiseAbs(), cold.results().active_set.cwiseAbs()) << seed << " " << f;
      // The same gradient again: the same numbers, bit for bit.
      ASSERT_EQ(solve(qp, c), QpStatus::solved);
      EXPECT_EQ(qp.results().z, warm.z) << seed << " " << f;
      EXPECT_EQ(qp.results().iterations, 0) << seed << " " << f;
    }
  }
  EXPECT_GT(checked_without_steps, 6);  // the prepared check itself was exercised
}

TEST_F(DenseQpTest, RtiSequenceOfSlowlyVaryingQps) {
  // Prepare (set_matrices) and feedback (solve) every step on a drifting QP.
  const int n = 44;
  const int m = 30;
  Qp p = random_qp(n, m, 15);
  Rng rng(16);
  DenseQp qp(n, m);
  int warm_iterations = 0;
  int steps = 0;
  for (int k = 0; k < 40; ++k) {
    const MatrixXd dh = 2e-3 * rng.normal(n, n);
    p.H += dh * dh.transpose();
    p.C += 2e-3 * rng.normal(m, n);
    p.g += 2e-2 * rng.normal_vec(n);
    ASSERT_EQ(prepare_and_solve(qp, p), QpStatus::solved) << k;
    expect_kkt(p, qp.results(), fmt::format("RTI step {}", k));
    if (k > 0) {
      warm_iterations += qp.results().iterations;
      ++steps;
    }
  }
  EXPECT_LT(warm_iterations, 3 * steps);  // a handful of changes per step, not a cold solve
}

// ---------------------------------------------------------------------------------------------
// Invalid input and configuration.

TEST_F(DenseQpTest, SettingsValidationNamesTheField) {
  const auto field_of = [](const DenseQpSettings& s) {
    try {
      s.validate();
    } catch (const sightline::InvalidArgument& e) {
      return e.field();
    }
    return std::string("(none)");
  };
  EXPECT_EQ(field_of(DenseQpSettings{}), "(none)");
  DenseQpSettings s;
  s.max_iterations = -1;
  EXPECT_EQ(field_of(s), "DenseQpSettings.max_iterations");
  s = {};
  s.primal_tolerance = 0.0;
  EXPECT_EQ(field_of(s), "DenseQpSettings.primal_tolerance");
  s = {};
  s.dual_tolerance = std::nan("");
  EXPECT_EQ(field_of(s), "DenseQpSettings.dual_tolerance");
  s = {};
  s.pivot_tolerance = 2.0;
  EXPECT_EQ(field_of(s), "DenseQpSettings.pivot_tolerance");
  s = {};
  s.dependence_tolerance = -1e-3;
  EXPECT_EQ(field_of(s), "DenseQpSettings.dependence_tolerance");
  s = {};
  s.symmetry_tolerance = -1.0;
  EXPECT_EQ(field_of(s), "DenseQpSettings.symmetry_tolerance");
  s = {};
  s.pivot_tolerance = 0.0;
  EXPECT_THROW(DenseQp(3, 1, s), sightline::InvalidArgument);
  EXPECT_THROW(DenseQp(0, 1), sightline::InvalidArgument);
  EXPECT_THROW(DenseQp(3, -1), sightline::InvalidArgument);
}

TEST_F(DenseQpTest, LowerTriangleModeReadsOnlyTheLowerTriangle) {
  for (unsigned seed = 1; seed <= 20; ++seed) {
    Qp p = random_qp(8, 6, 300 + seed);
    p.H = (0.5 * (p.H + p.H.transpose())).eval();  // exactly symmetric: both modes store the same H
    DenseQp full(8, 6), lower(8, 6);
    const QpStatus expected = prepare_and_solve(full, p);
    MatrixXd upper_garbage = p.H;  // never read in lower mode: NaN and a wildly asymmetric entry
    upper_garbage.triangularView<Eigen::StrictlyUpper>().setConstant(std::nan(""));
    upper_garbage(0, 7) = 1e9;
    ASSERT_EQ(lower.set_matrices(upper_garbage, p.C, HessianTriangle::lower), QpStatus::solved) << seed;
    ASSERT_EQ(solve(lower, p), expected) << seed;
    EXPECT_TRUE(lower.results().z == full.results().z) << seed;  // bitwise
    EXPECT_EQ(lower.results().objective, full.results().objective) << seed;
    EXPECT_TRUE(lower.results().active_set == full.results().active_set) << seed;
    EXPECT_TRUE(lower.results().y_row == full.results().y_row) << seed;
  }
}

TEST_F(DenseQpTest, LowerTriangleModeStillRejectsBadInput) {
  const Qp p = random_qp(6, 4, 17);
  DenseQp qp(6, 4);
  MatrixXd bad = p.H;
  bad(2, 1) = std::nan("");
  EXPECT_EQ(qp.set_matrices(bad, p.C, HessianTriangle::lower), QpStatus::invalid_input);
  bad = p.H;
  bad(5, 5) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(qp.set_matrices(bad, p.C, HessianTriangle::lower), QpStatus::invalid_input);
  MatrixXd badc = p.C;
  badc(1, 1) = std::nan("");
  EXPECT_EQ(qp.set_matrices(p.H, badc, HessianTriangle::lower), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_matrices(MatrixXd::Identity(5, 5), p.C, HessianTriangle::lower), QpStatus::invalid_input);
  EXPECT_EQ(solve(qp, p), QpStatus::invalid_input);  // the failed matrices are not used
  EXPECT_EQ(qp.set_matrices(-MatrixXd::Identity(6, 6), p.C, HessianTriangle::lower), QpStatus::not_convex);
  EXPECT_EQ(qp.set_matrices(p.H, p.C, HessianTriangle::lower), QpStatus::solved);
}

// ---- set_factored_hessian: H given as U U', U upper triangular.

// The Cholesky factorisation of H in reverse variable order, H = U U' (what a backward Riccati
// recursion gives for a condensed optimal-control Hessian).
MatrixXd reverse_cholesky_factor(const MatrixXd& H) {
  const Eigen::Index n = H.rows();
  const MatrixXd J = MatrixXd::Identity(n, n).rowwise().reverse();
  const MatrixXd L = (J * H * J).llt().matrixL();
  return J * L * J;
}

// U with NaN below the diagonal, which set_factored_hessian must never read.
MatrixXd with_lower_garbage(MatrixXd U) {
  U.triangularView<Eigen::StrictlyLower>().setConstant(std::nan(""));
  return U;
}

TEST_F(DenseQpTest, FactoredHessianSolvesTheSameQpsAsTheMatrix) {
  for (unsigned seed = 1; seed <= 30; ++seed) {
    const int n = 12, m = 9;
    Qp p = random_qp(n, m, 500 + seed);
    // The last two variables coupled to nothing in H (as the RTI's slacks): U^-1 e_k's shortcut.
    p.H.bottomLeftCorner(2, n - 2).setZero();
    p.H.topRightCorner(n - 2, 2).setZero();
    p.H(n - 1, n - 2) = p.H(n - 2, n - 1) = 0.0;
    const MatrixXd U = reverse_cholesky_factor(p.H);
    ASSERT_LE((U * U.transpose() - p.H).cwiseAbs().maxCoeff(), 1e-12) << seed;
    for (WarmStart mode : {WarmStart::cold, WarmStart::previous, WarmStart::given}) {
      DenseQpSettings st;
      st.warm_start = mode;
      DenseQpSettings so = st;  // the factor's orthogonal form alone, against its listed form
      so.listed_form = false;
      DenseQp dense(n, m, st), factored(n, m, st), orth(n, m, so);
      Rng rng(900 + seed);
      for (int step = 0; step < 4; ++step) {  // a drifting g: the warm starts have work to do
        const std::string what = fmt::format("seed {} mode {} step {}", seed, to_string(mode), step);
        if (mode == WarmStart::given && step == 1) {
          ASSERT_EQ(dense.set_warm_start(dense.results().active_set), QpStatus::solved);
          ASSERT_EQ(factored.set_warm_start(dense.results().active_set), QpStatus::solved);
          ASSERT_EQ(orth.set_warm_start(dense.results().active_set), QpStatus::solved);
        }
        ASSERT_EQ(dense.set_matrices(p.H, p.C), QpStatus::solved) << what;
        ASSERT_EQ(factored.set_factored_hessian(with_lower_garbage(U), p.C), QpStatus::solved) << what;
        ASSERT_EQ(orth.set_factored_hessian(with_lower_garbage(U), p.C), QpStatus::solved) << what;
        const QpStatus expected = solve(dense, p);
        ASSERT_EQ(solve(factored, p), expected) << what;
        ASSERT_EQ(solve(orth, p), expected) << what;
        const DenseQpResults& a = dense.results();
        const DenseQpResults& b = factored.results();
        if (expected != QpStatus::solved) continue;
        const double bs = std::max(1.0, b.z.lpNorm<Eigen::Infinity>());
        EXPECT_LE((orth.results().z - b.z).lpNorm<Eigen::Infinity>(), 1e-8 * bs) << what;
        EXPECT_TRUE(orth.results().active_set == b.active_set) << what;
        expect_kkt(p, b, what);
        const double zs = std::max(1.0, a.z.lpNorm<Eigen::Infinity>());
        EXPECT_LE((a.z - b.z).lpNorm<Eigen::Infinity>(), 1e-8 * zs) << what;
        EXPECT_TRUE(a.active_set == b.active_set) << what;
        EXPECT_NEAR(a.objective, b.objective, 1e-9 * (1.0 + std::abs(a.objective))) << what;
        EXPECT_LE(b.dual_residual, 1e-8 * std::max(1.0, p.g.lpNorm<Eigen::Infinity>())) << what;
        p.g += 0.3 * rng.normal_vec(n);
      }
    }
  }
}

// solve_factored: the gradient given as ghat = U^-1 g. The same solutions, active sets,
// objectives and residuals as solve(g), cold and warm, with a drifting g so that some solves
// change the active set (those form g = U ghat) and others are solved by the prepared check.
TEST_F(DenseQpTest, FactoredGradientSolvesTheSameQpsAsTheGradient) {
  int with_changes = 0, without_changes = 0;
  for (unsigned seed = 1; seed <= 30; ++seed) {
    const int n = 12, m = 9;
    Qp p = random_qp(n, m, 1500 + seed);
    p.H.bottomLeftCorner(1, n - 1).setZero();  // a slack-like last variable, as in the RTI
    p.H.topRightCorner(n - 1, 1).setZero();
    const MatrixXd U = reverse_cholesky_factor(p.H);
    for (WarmStart mode : {WarmStart::cold, WarmStart::previous}) {
      DenseQpSettings st;
      st.warm_start = mode;
      DenseQp plain(n, m, st), factored(n, m, st);
      Rng rng(1900 + seed);
      for (int step = 0; step < 6; ++step) {
        const std::string what = fmt::format("seed {} mode {} step {}", seed, to_string(mode), step);
        ASSERT_EQ(plain.set_factored_hessian(U, p.C), QpStatus::solved) << what;
        ASSERT_EQ(factored.set_factored_hessian(U, p.C), QpStatus::solved) << what;
        const VectorXd ghat = U.triangularView<Eigen::Upper>().solve(p.g);
        const QpStatus expected = solve(plain, p);
        ASSERT_EQ(factored.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu), expected) << what;
        const DenseQpResults& a = plain.results();
        const DenseQpResults& b = factored.results();
        const VectorXd drift = (step % 2 == 0 ? 0.05 : 0.6) * rng.normal_vec(n);
        if (expected != QpStatus::solved) {
          p.g += drift;
          continue;
        }
        expect_kkt(p, b, what);
        (b.active_set_changes > 0 ? with_changes : without_changes) += 1;
        EXPECT_EQ(a.active_set_changes, b.active_set_changes) << what;
        EXPECT_LE((a.z - b.z).lpNorm<Eigen::Infinity>(), 1e-9 * std::max(1.0, a.z.lpNorm<Eigen::Infinity>())) << what;
        EXPECT_TRUE(a.active_set == b.active_set) << what;
        EXPECT_NEAR(a.objective, b.objective, 1e-10 * (1.0 + std::abs(a.objective))) << what;
        EXPECT_LE(b.dual_residual, 1e-8 * std::max(1.0, p.g.lpNorm<Eigen::Infinity>())) << what;
        EXPECT_LE((a.y_row - b.y_row).lpNorm<Eigen::Infinity>(), 1e-8 * std::max(1.0, a.y_row.lpNorm<Eigen::Infinity>()))
            << what;
        p.g += drift;
      }
    }
  }
  // Both paths were taken: g formed for active-set changes, and the warm check that needs none.
  EXPECT_GT(with_changes, 20);
  EXPECT_GT(without_changes, 20);
}

// report_residuals off (RtiSolver's default) changes what a solve reports, not what it solves:
// bitwise the same z, multipliers, active set and counts, on every path (H or its factor, g or
// ghat, warm and cold, solved or not), and NaN for the three figures it skips.
TEST_F(DenseQpTest, WithoutResidualsTheSolutionIsBitwiseTheSame) {
  int solved = 0, unsolved = 0;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const int n = 10, m = 8;
    Qp p = random_qp(n, m, 2300 + seed);
    const MatrixXd U = reverse_cholesky_factor(p.H);
    for (const bool factor : {false, true}) {
      for (const WarmStart mode : {WarmStart::cold, WarmStart::previous}) {
        DenseQpSettings with_st;
        with_st.warm_start = mode;
        with_st.max_iterations = seed % 5 == 0 ? 2 : 0;  // some solves stop at the cap
        DenseQpSettings without_st = with_st;
        without_st.report_residuals = false;
        DenseQp with(n, m, with_st), without(n, m, without_st);
        Rng rng(2600 + seed);
        Qp q = p;
        for (int step = 0; step < 4; ++step) {
          const std::string what = fmt::format("seed {} factor {} mode {} step {}", seed, factor, to_string(mode), step);
          const auto [a, b] = prepare_and_solve_both(with, without, q, U, factor, what);
          ASSERT_EQ(a, b) << what;
          (a == QpStatus::solved ? solved : unsolved) += 1;
          const DenseQpResults& ra = with.results();
          const DenseQpResults& rb = without.results();
          EXPECT_TRUE(ra.z == rb.z) << what;
          EXPECT_TRUE(ra.y_bound == rb.y_bound) << what;
          EXPECT_TRUE(ra.y_row == rb.y_row) << what;
          EXPECT_TRUE(ra.active_set == rb.active_set) << what;
          EXPECT_EQ(ra.iterations, rb.iterations) << what;
          EXPECT_EQ(ra.active_set_changes, rb.active_set_changes) << what;
          EXPECT_TRUE(std::isnan(rb.objective) && std::isnan(rb.primal_residual) && std::isnan(rb.dual_residual))
              << what;
          if (a == QpStatus::solved) {
            EXPECT_TRUE(std::isfinite(ra.objective) && std::isfinite(ra.dual_residual)) << what;
          }
          q.g += 0.3 * rng.normal_vec(n);
        }
      }
    }
  }
  EXPECT_GT(solved, 100);
  EXPECT_GT(unsolved, 5);
}

// record_times off (RtiSolver's default): both times NaN, the solve bitwise the same; on,
// both are finite and non-negative, for the setup of H and of a factor.
TEST_F(DenseQpTest, WithoutTimesBothAreNaNAndTheSolutionIsTheSame) {
  const int n = 10, m = 8;
  const Qp p = random_qp(n, m, 2700);
  const MatrixXd U = reverse_cholesky_factor(p.H);
  for (const bool factor : {false, true}) {
    DenseQpSettings off_st;
    off_st.record_times = false;
    DenseQp on(n, m), off(n, m, off_st);
    const auto [a, b] = prepare_and_solve_both(on, off, p, U, factor, fmt::format("factor {}", factor));
    ASSERT_EQ(a, QpStatus::solved) << "factor " << factor;
    ASSERT_EQ(b, a) << "factor " << factor;
    EXPECT_TRUE(on.results().z == off.results().z) << "factor " << factor;
    EXPECT_TRUE(on.results().y_row == off.results().y_row) << "factor " << factor;
    EXPECT_TRUE(std::isnan(off.results().solve_time_us) && std::isnan(off.results().setup_time_us))
        << "factor " << factor;
    for (const double t : {on.results().solve_time_us, on.results().setup_time_us})
      EXPECT_TRUE(std::isfinite(t) && t >= 0.0) << "factor " << factor << ": " << t;
  }
}

// C given as C' (ConstraintsTransposed, from a row-major C as the condenser stores it): the
// same QPs as with C, for both preparations.
TEST_F(DenseQpTest, TransposedRowsGiveTheSameQpsAsTheRows) {
  using RowMajorXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const int n = 7 + static_cast<int>(seed % 4), m = 5 + static_cast<int>(seed % 6);  // odd and even n
    const Qp p = random_qp(n, m, 2100 + seed);
    const RowMajorXd Crow = p.C;
    const DenseQp::ConstraintsTransposed Ct{Crow.transpose()};
    const MatrixXd U = reverse_cholesky_factor(p.H);
    for (bool factored : {false, true}) {
      const std::string what = fmt::format("seed {} factored {}", seed, factored);
      DenseQp by_rows(n, m), by_columns(n, m);
      ASSERT_EQ(factored ? by_rows.set_factored_hessian(U, p.C) : by_rows.set_matrices(p.H, p.C), QpStatus::solved);
      ASSERT_EQ(factored ? by_columns.set_factored_hessian(U, Ct) : by_columns.set_matrices(p.H, Ct), QpStatus::solved);
      const QpStatus expected = solve(by_rows, p);
      ASSERT_EQ(solve(by_columns, p), expected) << what;
      if (expected != QpStatus::solved) continue;
      expect_kkt(p, by_columns.results(), what);
      EXPECT_TRUE(by_rows.results().active_set == by_columns.results().active_set) << what;
      EXPECT_LE((by_rows.results().z - by_columns.results().z).lpNorm<Eigen::Infinity>(),
                1e-12 * std::max(1.0, by_rows.results().z.lpNorm<Eigen::Infinity>()))
          << what;
    }
  }
}

TEST_F(DenseQpTest, TransposedRowsAreChecked) {
  const Qp p = random_qp(6, 4, 23);
  const MatrixXd U = reverse_cholesky_factor(p.H);
  DenseQp qp(6, 4);
  MatrixXd Ct = p.C.transpose();
  EXPECT_EQ(qp.set_matrices(p.H, DenseQp::ConstraintsTransposed{p.C}), QpStatus::invalid_input);  // 4 x 6, not 6 x 4
  EXPECT_EQ(qp.set_factored_hessian(U, DenseQp::ConstraintsTransposed{p.C}), QpStatus::invalid_input);
  for (double bad : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    for (int entry : {0, 5, 13, 23}) {  // both lanes of the copy's pairs, first and last entries
      MatrixXd b = Ct;
      b(entry % 6, entry / 6) = bad;
      EXPECT_EQ(qp.set_matrices(p.H, DenseQp::ConstraintsTransposed{b}), QpStatus::invalid_input) << bad << entry;
      EXPECT_EQ(qp.set_factored_hessian(U, DenseQp::ConstraintsTransposed{b}), QpStatus::invalid_input) << bad << entry;
      EXPECT_EQ(solve(qp, p), QpStatus::invalid_input);  // the failed matrices are not used
    }
  }
  EXPECT_EQ(qp.set_factored_hessian(U, DenseQp::ConstraintsTransposed{Ct}), QpStatus::solved);
  EXPECT_EQ(solve(qp, p), QpStatus::solved);
  expect_kkt(p, qp.results(), "transposed rows");
}

// ---- detail::DenseQpBorrow (the RTI's way in): U and C' read where they lie, nothing copied.

using RowMajorMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

DenseQp::MatView view(const MatrixXd& A) { return {A.data(), A.rows(), A.cols(), Eigen::OuterStride<>(A.outerStride())}; }
// C' of a row-major C where it lies (as RtiSolver borrows its condenser's C).
DenseQp::MatView transposed_view(const RowMajorMat& C) {
  return {C.data(), C.cols(), C.rows(), Eigen::OuterStride<>(C.outerStride())};
}
QpStatus borrow_factor(DenseQp& qp, const DenseQp::MatView& U, const DenseQp::MatView& Ct) {
  return sightline::detail::DenseQpBorrow::factored_hessian(qp, U, Ct);
}

// Against set_factored_hessian with the same U and C: the same statuses, solutions,
// multipliers and active sets, bitwise (the caller's storage has the layout of the QP's own
// copies), cold and warm, with a drifting g and solve() as well as solve_factored(). Then the
// same storage inside larger matrices (other outer strides): the same to round-off.
TEST_F(DenseQpTest, BorrowedFactorSolvesAsTheCopiedOne) {
  int changes = 0;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const int n = 9 + static_cast<int>(seed % 5), m = 4 + static_cast<int>(seed % 7);
    Qp p = random_qp(n, m, 3100 + seed);
    const MatrixXd U = with_lower_garbage(reverse_cholesky_factor(p.H));  // borrowed: lower never read
    const RowMajorMat C = p.C;
    MatrixXd Ubig = MatrixXd::Constant(n + 3, n + 2, std::nan(""));  // U inside: outer stride n + 3
    Ubig.topLeftCorner(n, n) = U;
    RowMajorMat Cbig = RowMajorMat::Constant(m + 1, n + 5, std::nan(""));  // C' stride n + 5
    Cbig.topLeftCorner(m, n) = C;
    const DenseQp::MatView Uv(Ubig.data(), n, n, Eigen::OuterStride<>(Ubig.outerStride()));
    const DenseQp::MatView Ctv(Cbig.data(), n, m, Eigen::OuterStride<>(Cbig.outerStride()));
    for (WarmStart mode : {WarmStart::cold, WarmStart::previous}) {
      DenseQpSettings st;
      st.warm_start = mode;
      DenseQp copied(n, m, st), borrowed(n, m, st), strided(n, m, st);
      Rng rng(3300 + seed);
      for (int step = 0; step < 4; ++step) {
        const std::string what = fmt::format("seed {} mode {} step {}", seed, to_string(mode), step);
        ASSERT_EQ(copied.set_factored_hessian(U, DenseQp::ConstraintsTransposed{C.transpose()}), QpStatus::solved)
            << what;
        ASSERT_EQ(borrow_factor(borrowed, view(U), transposed_view(C)), QpStatus::solved) << what;
        ASSERT_EQ(borrow_factor(strided, Uv, Ctv), QpStatus::solved) << what;
        const VectorXd ghat = U.triangularView<Eigen::Upper>().solve(p.g);
        const bool factored = step % 2 == 1;
        const auto solve_on = [&](DenseQp& qp) {
          return factored ? qp.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu) : solve(qp, p);
        };
        const QpStatus expected = solve_on(copied);
        ASSERT_EQ(solve_on(borrowed), expected) << what;
        ASSERT_EQ(solve_on(strided), expected) << what;
        const DenseQpResults& a = copied.results();
        const DenseQpResults& b = borrowed.results();
        changes += a.active_set_changes > 0;
        EXPECT_TRUE(a.z == b.z && a.y_bound == b.y_bound && a.y_row == b.y_row) << what;
        EXPECT_TRUE(a.active_set == b.active_set) << what;
        EXPECT_EQ(a.iterations, b.iterations) << what;
        if (expected == QpStatus::solved) {
          expect_kkt(p, b, what);
          const DenseQpResults& c = strided.results();
          EXPECT_TRUE(a.active_set == c.active_set) << what;
          EXPECT_LE((a.z - c.z).lpNorm<Eigen::Infinity>(), 1e-12 * std::max(1.0, a.z.lpNorm<Eigen::Infinity>()))
              << what;
        }
        p.g += 0.3 * rng.normal_vec(n);
      }
    }
  }
  EXPECT_GT(changes, 10);  // the warm starts had work to do
}

// The same checks as set_factored_hessian (FactoredHessianRejectsBadInput), on the caller's
// storage, plus the view's own: wrong sizes and an outer stride below n.
TEST_F(DenseQpTest, BorrowedFactorIsChecked) {
  const Qp p = random_qp(6, 4, 19);
  const MatrixXd U = reverse_cholesky_factor(p.H);
  const RowMajorMat C = p.C;
  DenseQp qp(6, 4);
  const auto borrow = [&](const MatrixXd& u, const RowMajorMat& c) {
    return borrow_factor(qp, view(u), transposed_view(c));
  };
  EXPECT_EQ(borrow(MatrixXd::Identity(5, 5), C), QpStatus::invalid_input);
  EXPECT_EQ(borrow(U, RowMajorMat::Zero(4, 5)), QpStatus::invalid_input);
  EXPECT_EQ(borrow_factor(qp, view(U), view(p.C)), QpStatus::invalid_input);  // C (4 x 6), not C'
  EXPECT_EQ(borrow_factor(qp, DenseQp::MatView(U.data(), 6, 6, Eigen::OuterStride<>(5)), transposed_view(C)),
            QpStatus::invalid_input);
  EXPECT_EQ(borrow_factor(qp, view(U), DenseQp::MatView(C.data(), 6, 4, Eigen::OuterStride<>(5))),
            QpStatus::invalid_input);
  for (double bad : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    for (const auto& [r, k] : std::initializer_list<std::pair<int, int>>{{0, 0}, {1, 3}, {0, 5}, {5, 5}}) {  // upper
      MatrixXd u = U;
      u(r, k) = bad;
      EXPECT_EQ(borrow(u, C), QpStatus::invalid_input) << bad << r << k;
      EXPECT_EQ(solve(qp, p), QpStatus::invalid_input);  // the failed matrices are not used
    }
    for (int entry : {0, 5, 13, 23}) {
      RowMajorMat c = C;
      c(entry / 6, entry % 6) = bad;
      EXPECT_EQ(borrow(U, c), QpStatus::invalid_input) << bad << entry;
    }
  }
  MatrixXd u = U;
  u(2, 2) = 0.0;  // singular
  EXPECT_EQ(borrow(u, C), QpStatus::not_convex);
  EXPECT_EQ(solve(qp, p), QpStatus::not_convex);
  u(2, 2) = -U(2, 2);
  EXPECT_EQ(borrow(u, C), QpStatus::not_convex);
  u(2, 2) = 1e-7 * U(2, 2);  // below pivot_tolerance
  EXPECT_EQ(borrow(u, C), QpStatus::not_convex);
  const MatrixXd garbage_below = with_lower_garbage(U);  // named: the QP reads it in the solve
  EXPECT_EQ(borrow(garbage_below, C), QpStatus::solved);
  EXPECT_EQ(solve(qp, p), QpStatus::solved);
  expect_kkt(p, qp.results(), "borrowed");
}

// After a borrow, the copying calls and set_dimensions() stop reading the caller's storage:
// the borrowed matrices poisoned afterwards change nothing.
TEST_F(DenseQpTest, CopyingAfterABorrowForgetsTheBorrowedStorage) {
  const Qp p = random_qp(8, 5, 41);
  const MatrixXd U = reverse_cholesky_factor(p.H);
  for (int how = 0; how < 3; ++how) {
    const std::string what = fmt::format("how {}", how);
    MatrixXd u = U;
    RowMajorMat c = p.C;
    DenseQp qp(8, 5), reference(8, 5);
    ASSERT_EQ(borrow_factor(qp, view(u), transposed_view(c)), QpStatus::solved) << what;
    if (how == 0) {
      ASSERT_EQ(qp.set_factored_hessian(U, p.C), QpStatus::solved) << what;
    } else if (how == 1) {
      ASSERT_EQ(qp.set_matrices(p.H, p.C), QpStatus::solved) << what;
    } else {  // smaller, then back: the matrices must be set again, and are copied
      ASSERT_EQ(qp.set_dimensions(7, 5), QpStatus::solved) << what;
      EXPECT_EQ(solve(qp, random_qp(7, 5, 41)), QpStatus::invalid_input) << what;
      ASSERT_EQ(qp.set_dimensions(8, 5), QpStatus::solved) << what;
      ASSERT_EQ(qp.set_factored_hessian(U, p.C), QpStatus::solved) << what;
    }
    u.setConstant(std::nan(""));
    c.setConstant(std::nan(""));
    ASSERT_EQ(reference.set_factored_hessian(U, p.C), QpStatus::solved) << what;
    const QpStatus expected = solve(reference, p);
    ASSERT_EQ(expected, QpStatus::solved) << what;
    ASSERT_EQ(solve(qp, p), expected) << what;
    expect_kkt(p, qp.results(), what);
    EXPECT_TRUE(qp.results().active_set == reference.results().active_set) << what;
  }
}

// Rows with large entries: 1e100 (squares 1e200) is solved like any row, with C and with C';
// 1e200, whose squares overflow, is not representable for the method and is invalid_input
// (before, its scale 1 / inf = 0 hid its violations and the solve ended primal_infeasible).
TEST_F(DenseQpTest, RowsWhoseSquaresOverflowAreInvalidInput) {
  const int n = 4;
  Qp p;
  p.H = MatrixXd::Identity(n, n);
  p.g = VectorXd::Constant(n, -1.0);  // unconstrained minimiser z = 1
  p.lb = VectorXd::Constant(n, -kInf);
  p.ub = VectorXd::Constant(n, kInf);
  p.cl = VectorXd::Constant(1, -kInf);
  p.cu = VectorXd::Zero(1);  // c (z_0 + z_1) <= 0
  for (double c : {1e100, 1e200}) {
    p.C = MatrixXd::Zero(1, n);
    p.C(0, 0) = p.C(0, 1) = c;
    const MatrixXd Ct = p.C.transpose();
    for (bool transposed : {false, true}) {
      const std::string what = fmt::format("c {} transposed {}", c, transposed);
      DenseQp qp(n, 1);
      const QpStatus s = transposed ? qp.set_matrices(p.H, DenseQp::ConstraintsTransposed{Ct}) : qp.set_matrices(p.H, p.C);
      if (c > 1e150) {
        EXPECT_EQ(s, QpStatus::invalid_input) << what;
        const MatrixXd U = MatrixXd::Identity(n, n);  // H = I = U U'
        const QpStatus f =
            transposed ? qp.set_factored_hessian(U, DenseQp::ConstraintsTransposed{Ct}) : qp.set_factored_hessian(U, p.C);
        EXPECT_EQ(f, QpStatus::invalid_input) << what;
        continue;
      }
      ASSERT_EQ(s, QpStatus::solved) << what;
      ASSERT_EQ(solve(qp, p), QpStatus::solved) << what;
      const VectorXd& z = qp.results().z;
      EXPECT_NEAR(z[0] + z[1], 0.0, 1e-12) << what;
      EXPECT_NEAR(z[2], 1.0, 1e-12) << what;
    }
  }
}

TEST_F(DenseQpTest, FactoredGradientNeedsAFactorAndFiniteValues) {
  const Qp p = random_qp(6, 4, 21);
  const MatrixXd U = reverse_cholesky_factor(p.H);
  const VectorXd ghat = U.triangularView<Eigen::Upper>().solve(p.g);
  DenseQp qp(6, 4);
  EXPECT_EQ(qp.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu), QpStatus::invalid_input);  // no matrices yet
  ASSERT_EQ(qp.set_matrices(p.H, p.C), QpStatus::solved);
  EXPECT_EQ(qp.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu), QpStatus::invalid_input);  // H, not U: no ghat
  ASSERT_EQ(qp.set_factored_hessian(U, p.C), QpStatus::solved);
  VectorXd bad = ghat;
  bad[3] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(qp.solve_factored(bad, p.lb, p.ub, p.cl, p.cu), QpStatus::invalid_input);
  bad[3] = std::nan("");
  EXPECT_EQ(qp.solve_factored(bad, p.lb, p.ub, p.cl, p.cu), QpStatus::invalid_input);
  EXPECT_EQ(qp.solve_factored(ghat.head(5), p.lb, p.ub, p.cl, p.cu), QpStatus::invalid_input);
  EXPECT_EQ(qp.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu), QpStatus::solved);
  expect_kkt(p, qp.results(), "solve_factored");
  // A plain solve afterwards reads g again.
  EXPECT_EQ(solve(qp, p), QpStatus::solved);
  expect_kkt(p, qp.results(), "solve after solve_factored");
}

// The dual steps need J = U^-T Q from scratch (ensure_factor, invert_factor's upper branch):
// a cold solve with many constraints to add, compared with the dense path.
TEST_F(DenseQpTest, FactoredHessianColdSolvesNeedingManySteps) {
  for (unsigned seed = 1; seed <= 12; ++seed) {
    const int n = seed <= 10 ? 30 : 200, m = seed <= 10 ? 40 : 150;
    const Qp p = random_qp(n, m, 700 + seed, 0.1, 0.05);
    DenseQpSettings st;
    st.warm_start = WarmStart::cold;
    DenseQp dense(n, m, st), factored(n, m, st);
    const QpStatus expected = prepare_and_solve(dense, p);
    ASSERT_EQ(factored.set_factored_hessian(reverse_cholesky_factor(p.H), p.C), QpStatus::solved);
    ASSERT_EQ(solve(factored, p), expected) << seed;
    if (expected != QpStatus::solved) continue;
    EXPECT_GT(factored.results().iterations, 3) << seed;
    expect_kkt(p, factored.results(), fmt::format("seed {}", seed));
    EXPECT_LE((dense.results().z - factored.results().z).lpNorm<Eigen::Infinity>(),
              1e-8 * std::max(1.0, dense.results().z.lpNorm<Eigen::Infinity>()))
        << seed;
  }
}

// U = I + 1e-3 (superdiagonal): U^-1 holds (-1e-3)^(j-i), far below 1e-154 away from the
// diagonal, so the Givens rotations that add bounds meet pairs whose squares underflow (they
// made the RTI's z NaN at N = 40 before givens() fell back to hypot).
TEST_F(DenseQpTest, FactoredHessianWithUnderflowingInverseEntries) {
  const int n = 80;
  MatrixXd U = MatrixXd::Identity(n, n);
  for (int i = 0; i + 1 < n; ++i) U(i, i + 1) = 1e-3;
  Qp p;
  p.H = U * U.transpose();
  p.C = MatrixXd::Zero(0, n);
  p.cl = p.cu = VectorXd::Zero(0);
  p.g = VectorXd::Constant(n, -3.0);
  p.lb = VectorXd::Constant(n, -kInf);
  p.ub = VectorXd::Constant(n, kInf);
  for (int j = 0; j < n; j += 3) p.ub[j] = 1.0;  // active: the minimiser is near 3
  DenseQpSettings st;
  st.warm_start = WarmStart::cold;
  DenseQp dense(n, 0, st), factored(n, 0, st);
  ASSERT_EQ(prepare_and_solve(dense, p), QpStatus::solved);
  ASSERT_EQ(factored.set_factored_hessian(U, p.C), QpStatus::solved);
  ASSERT_EQ(solve(factored, p), QpStatus::solved);
  ASSERT_TRUE(factored.results().z.allFinite());
  EXPECT_GT(factored.results().active_set.cwiseAbs().sum(), 20);
  EXPECT_LE((factored.results().z - dense.results().z).lpNorm<Eigen::Infinity>(), 1e-9);
  expect_kkt(p, factored.results(), "underflowing U^-1");
  expect_kkt(p, dense.results(), "underflowing U^-1, dense");
}

TEST_F(DenseQpTest, FactoredHessianRejectsBadInput) {
  const Qp p = random_qp(6, 4, 19);
  const MatrixXd U = reverse_cholesky_factor(p.H);
  DenseQp qp(6, 4);
  EXPECT_EQ(qp.set_factored_hessian(MatrixXd::Identity(5, 5), p.C), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_factored_hessian(U, MatrixXd::Zero(4, 5)), QpStatus::invalid_input);
  MatrixXd bad = U;
  bad(1, 4) = std::nan("");
  EXPECT_EQ(qp.set_factored_hessian(bad, p.C), QpStatus::invalid_input);
  bad = U;
  bad(3, 3) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(qp.set_factored_hessian(bad, p.C), QpStatus::invalid_input);
  MatrixXd badc = p.C;
  badc(2, 0) = std::nan("");
  EXPECT_EQ(qp.set_factored_hessian(U, badc), QpStatus::invalid_input);
  EXPECT_EQ(solve(qp, p), QpStatus::invalid_input);  // the failed matrices are not used
  bad = U;
  bad(2, 2) = 0.0;  // singular
  EXPECT_EQ(qp.set_factored_hessian(bad, p.C), QpStatus::not_convex);
  EXPECT_EQ(solve(qp, p), QpStatus::not_convex);
  bad(2, 2) = -U(2, 2);  // U U' is still H, but the factor is not the one with a positive diagonal
  EXPECT_EQ(qp.set_factored_hessian(bad, p.C), QpStatus::not_convex);
  bad(2, 2) = 1e-7 * U(2, 2);  // pivot 1e-14 of H's scale: below pivot_tolerance
  EXPECT_EQ(qp.set_factored_hessian(bad, p.C), QpStatus::not_convex);
  EXPECT_EQ(qp.set_factored_hessian(MatrixXd::Zero(6, 6), p.C), QpStatus::not_convex);
  EXPECT_EQ(qp.set_factored_hessian(U, p.C), QpStatus::solved);
  EXPECT_EQ(solve(qp, p), QpStatus::solved);
  // set_matrices after the factored path uses H again.
  EXPECT_EQ(qp.set_matrices(p.H, p.C), QpStatus::solved);
  expect_kkt(p, qp.results(), "set_matrices after set_factored_hessian");
}

TEST_F(DenseQpTest, InvalidInputIsAStatusNotACrash) {
  const Qp p = random_qp(6, 4, 17);
  DenseQp qp(6, 4);
  EXPECT_EQ(solve(qp, p), QpStatus::invalid_input);  // no matrices yet

  EXPECT_EQ(qp.set_matrices(MatrixXd::Identity(5, 5), p.C), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_matrices(p.H, MatrixXd::Zero(4, 5)), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_matrices(p.H, MatrixXd::Zero(3, 6)), QpStatus::invalid_input);
  MatrixXd bad = p.H;
  bad(1, 2) = std::nan("");
  EXPECT_EQ(qp.set_matrices(bad, p.C), QpStatus::invalid_input);
  bad = p.H;
  bad(1, 2) += 1e-3;  // not symmetric
  EXPECT_EQ(qp.set_matrices(bad, p.C), QpStatus::invalid_input);
  MatrixXd badc = p.C;
  badc(0, 0) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(qp.set_matrices(p.H, badc), QpStatus::invalid_input);
  EXPECT_EQ(solve(qp, p), QpStatus::invalid_input);  // the failed matrices are not used

  ASSERT_EQ(qp.set_matrices(p.H, p.C), QpStatus::solved);
  EXPECT_EQ(qp.solve(VectorXd::Zero(5), p.lb, p.ub, p.cl, p.cu), QpStatus::invalid_input);
  EXPECT_EQ(qp.solve(p.g, VectorXd::Zero(7), p.ub, p.cl, p.cu), QpStatus::invalid_input);
  EXPECT_EQ(qp.solve(p.g, p.lb, p.ub, VectorXd::Zero(3), p.cu), QpStatus::invalid_input);
  EXPECT_EQ(qp.solve(p.g, p.lb, p.ub, p.cl, VectorXd::Zero(5)), QpStatus::invalid_input);
  VectorXd g = p.g;
  g[0] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(qp.solve(g, p.lb, p.ub, p.cl, p.cu), QpStatus::invalid_input);
  g[0] = std::nan("");
  EXPECT_EQ(qp.solve(g, p.lb, p.ub, p.cl, p.cu), QpStatus::invalid_input);
  VectorXd cu = p.cu;
  cu[2] = std::nan("");
  EXPECT_EQ(qp.solve(p.g, p.lb, p.ub, p.cl, cu), QpStatus::invalid_input);
  EXPECT_EQ(qp.results().status, QpStatus::invalid_input);
  EXPECT_FALSE(std::isfinite(qp.results().dual_residual));

  EXPECT_EQ(qp.set_warm_start(VectorXi::Zero(9)), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_warm_start(VectorXi::Constant(10, 2)), QpStatus::invalid_input);
  EXPECT_EQ(qp.settings().warm_start, WarmStart::previous);  // unchanged by the rejected sets

  EXPECT_EQ(solve(qp, p), QpStatus::solved);  // and it still works
  expect_kkt(p, qp.results(), "after invalid input");
}

TEST_F(DenseQpTest, StatusNames) {
  const std::set<std::string_view> names = {
      sightline::to_string(QpStatus::solved), sightline::to_string(QpStatus::max_iterations),
      sightline::to_string(QpStatus::primal_infeasible), sightline::to_string(QpStatus::not_convex),
      sightline::to_string(QpStatus::invalid_input)};
  EXPECT_EQ(names.size(), 5u);
  EXPECT_EQ(names.count("unknown"), 0u);
  EXPECT_EQ(sightline::to_string(QpStatus::primal_infeasible), "primal_infeasible");
  EXPECT_EQ(sightline::to_string(WarmStart::given), "given");
}

// ---------------------------------------------------------------------------------------------
// No heap allocation after construction.

struct AllocationGuard {
  AllocationGuard() {
    asserts = dense_qp_test::eigen_assert_failures.load();
    dense_qp_test::new_calls = 0;
    dense_qp_test::counting_new = true;
    Eigen::internal::set_is_malloc_allowed(false);
  }
  ~AllocationGuard() { release(); }
  void release() {
    Eigen::internal::set_is_malloc_allowed(true);
    dense_qp_test::counting_new = false;
  }
  [[nodiscard]] int eigen_allocations() const { return dense_qp_test::eigen_assert_failures.load() - asserts; }
  int asserts = 0;
};

TEST_F(DenseQpTest, AllocationGuardCatchesAllocations) {
  // The guard used below can fail: an Eigen allocation and an operator new are both seen.
  dense_qp_test::assert_expected = true;
  AllocationGuard guard;
  Eigen::VectorXd v(16);
  std::vector<int>* w = new std::vector<int>(4);
  guard.release();
  EXPECT_EQ(guard.eigen_allocations(), 1);
  EXPECT_GE(dense_qp_test::new_calls.load(), 1);
  delete w;
  v.setZero();
  dense_qp_test::eigen_assert_failures -= guard.eigen_allocations();  // expected, not a failure
  dense_qp_test::assert_expected = false;
}

TEST_F(DenseQpTest, NoHeapAllocationInSetMatricesAndSolve) {
  const std::vector<std::pair<int, int>> sizes = {{1, 0}, {1, 2}, {44, 30}, {120, 240}, {330, 700}};
  for (const auto& [n, m] : sizes) {
    const Qp p = random_qp(n, m, 1200 + static_cast<unsigned>(n));
    Qp infeasible = p;  // rows 0 and 1 made contradicting: C_0 z >= 1 and C_0 z <= 0
    if (m >= 2) {
      infeasible.C.row(1) = infeasible.C.row(0);
      infeasible.cl.head(2) << 1.0, -kInf;
      infeasible.cu.head(2) << kInf, 0.0;
    }
    const VectorXd g_bad = VectorXd::Constant(n, std::nan(""));
    const MatrixXd not_convex = -p.H;
    VectorXi given = VectorXi::Zero(n + m);
    given[0] = 1;
    const MatrixXd U = reverse_cholesky_factor(p.H);
    DenseQp qp(n, m);  // allocates here, and only here
    const VectorXd ghat = U.triangularView<Eigen::Upper>().solve(p.g);
    const MatrixXd Ct = p.C.transpose();
    std::vector<QpStatus> st(23, QpStatus::invalid_input);
    {
      AllocationGuard guard;
      st[0] = qp.set_matrices(p.H, p.C);
      st[1] = solve(qp, p);               // cold: first solve
      st[2] = solve(qp, p);               // warm from the previous solve
      st[3] = qp.set_matrices(p.H, p.C);  // preparation refactorises the set
      st[4] = solve(qp, p);
      st[5] = qp.set_warm_start(given);  // warm from a given set
      st[6] = solve(qp, p);
      qp.set_warm_start(WarmStart::cold);
      st[7] = solve(qp, p);
      qp.set_warm_start(WarmStart::previous);
      qp.reset();
      st[8] = solve(qp, p);
      st[9] = qp.solve(g_bad, p.lb, p.ub, p.cl, p.cu);
      st[10] = qp.set_matrices(infeasible.H, infeasible.C);
      st[11] = solve(qp, infeasible);
      st[12] = qp.set_matrices(not_convex, p.C);
      st[13] = solve(qp, p);
      st[14] = qp.set_factored_hessian(U, p.C);
      st[15] = solve(qp, p);
      qp.set_warm_start(WarmStart::cold);
      st[16] = solve(qp, p);  // J = U^-T from scratch
      st[17] = qp.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu);  // cold: g formed from ghat
      qp.set_warm_start(WarmStart::previous);
      st[18] = qp.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu);
      st[19] = qp.set_factored_hessian(U, DenseQp::ConstraintsTransposed{Ct});
      st[20] = qp.set_matrices(p.H, DenseQp::ConstraintsTransposed{Ct});
      st[21] = borrow_factor(qp, DenseQp::MatView(U.data(), n, n, Eigen::OuterStride<>(n)),
                                          DenseQp::MatView(Ct.data(), n, m, Eigen::OuterStride<>(n)));
      st[22] = qp.solve_factored(ghat, p.lb, p.ub, p.cl, p.cu);
      guard.release();
      EXPECT_EQ(guard.eigen_allocations(), 0) << "n=" << n << " m=" << m;
      EXPECT_EQ(dense_qp_test::new_calls.load(), 0) << "n=" << n << " m=" << m;
      dense_qp_test::eigen_assert_failures -= guard.eigen_allocations();  // reported just above
    }
    for (std::size_t k = 0; k <= 8; ++k) EXPECT_EQ(st[k], QpStatus::solved) << "call " << k;
    EXPECT_EQ(st[9], QpStatus::invalid_input);
    EXPECT_EQ(st[10], QpStatus::solved);
    EXPECT_EQ(st[11], m >= 2 ? QpStatus::primal_infeasible : QpStatus::solved);
    EXPECT_EQ(st[12], QpStatus::not_convex);
    EXPECT_EQ(st[13], QpStatus::not_convex);
    for (std::size_t k = 14; k <= 22; ++k) EXPECT_EQ(st[k], QpStatus::solved) << "call " << k;
  }
}

// ---------------------------------------------------------------------------------------------
// Active dimensions below the capacity (set_dimensions), as the RTI uses them.

TEST_F(DenseQpTest, ActiveDimensionsBelowCapacityMatchAQpOfThatSize) {
  // One capacity-sized solver runs QPs of several sizes in turn, warm-started from the
  // previous one across the changes, and agrees with a solver built for exactly that size.
  constexpr int ncap = 14, mcap = 11;
  DenseQp big(ncap, mcap);
  const std::vector<std::array<int, 3>> cases = {
      {6, 4, 1}, {6, 4, 2}, {14, 11, 3}, {9, 0, 4}, {9, 7, 5}, {3, 11, 6}, {14, 2, 7}, {1, 0, 8}};
  for (const auto& [n, m, seed] : cases) {
    const Qp p = random_qp(n, m, 4000 + static_cast<unsigned>(seed));
    DenseQp ref(n, m);
    ASSERT_EQ(prepare_and_solve(ref, p), QpStatus::solved);
    ASSERT_EQ(big.set_dimensions(n, m), QpStatus::solved);
    EXPECT_EQ(big.num_variables(), n);
    EXPECT_EQ(big.num_rows(), m);
    EXPECT_EQ(big.capacity_variables(), ncap);
    EXPECT_EQ(big.capacity_rows(), mcap);
    QpStatus s = QpStatus::invalid_input;
    {
      AllocationGuard guard;
      s = prepare_and_solve(big, p);
      guard.release();
      EXPECT_EQ(guard.eigen_allocations(), 0);
      EXPECT_EQ(dense_qp_test::new_calls.load(), 0);
      dense_qp_test::eigen_assert_failures -= guard.eigen_allocations();
    }
    ASSERT_EQ(s, QpStatus::solved) << "n=" << n << " m=" << m;
    const DenseQpResults& r = big.results();
    const DenseQpResults& e = ref.results();
    const std::string what = "n=" + std::to_string(n) + " m=" + std::to_string(m);
    ASSERT_EQ(r.z.size(), ncap);
    ASSERT_EQ(r.y_row.size(), mcap);
    ASSERT_EQ(r.active_set.size(), ncap + mcap);
    EXPECT_LT((r.z.head(n) - e.z).lpNorm<Eigen::Infinity>(), 1e-7 * (1.0 + e.z.lpNorm<Eigen::Infinity>())) << what;
    EXPECT_NEAR(r.objective, e.objective, 1e-7 * (1.0 + std::abs(e.objective))) << what;
    EXPECT_LE(r.dual_residual, 1e-7 * (1.0 + p.g.lpNorm<Eigen::Infinity>())) << what;
    EXPECT_LE(r.primal_residual, kTol) << what;
    // Laid out at the capacity: row i at ncap + i, zeros beyond the active dimensions.
    EXPECT_EQ(r.active_set.head(n), e.active_set.head(n)) << what;
    EXPECT_EQ(r.active_set.segment(ncap, m), e.active_set.tail(m)) << what;
    EXPECT_TRUE((r.active_set.segment(n, ncap - n).array() == 0).all()) << what;
    EXPECT_TRUE((r.active_set.tail(mcap - m).array() == 0).all()) << what;
    EXPECT_TRUE(r.z.tail(ncap - n).isZero(0.0)) << what;
    EXPECT_TRUE(r.y_bound.tail(ncap - n).isZero(0.0)) << what;
    EXPECT_TRUE(r.y_row.tail(mcap - m).isZero(0.0)) << what;
    EXPECT_LT((r.y_row.head(m) - e.y_row).lpNorm<Eigen::Infinity>(), 1e-6 * (1.0 + e.y_row.lpNorm<Eigen::Infinity>()))
        << what;
    // The same QP again starts from its own solution: no step.
    ASSERT_EQ(prepare_and_solve(big, p), QpStatus::solved);
    EXPECT_EQ(big.results().iterations, 0) << what;
  }
}

TEST_F(DenseQpTest, ActiveDimensionsAreValidatedAndNeedNewMatrices) {
  const Qp p = random_qp(5, 3, 4100);
  DenseQp qp(7, 4);
  EXPECT_EQ(qp.set_dimensions(0, 1), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_dimensions(8, 1), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_dimensions(5, 5), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_dimensions(5, -1), QpStatus::invalid_input);
  EXPECT_EQ(qp.num_variables(), 7);  // unchanged by the rejected calls
  EXPECT_EQ(qp.num_rows(), 4);
  EXPECT_EQ(qp.set_matrices(p.H, p.C), QpStatus::invalid_input);  // 5 x 5 on a 7 x 7 problem
  ASSERT_EQ(qp.set_dimensions(5, 3), QpStatus::solved);
  ASSERT_EQ(prepare_and_solve(qp, p), QpStatus::solved);
  EXPECT_EQ(qp.solve(VectorXd::Zero(7), VectorXd::Zero(7), VectorXd::Zero(7), VectorXd::Zero(4),
                     VectorXd::Zero(4)),
            QpStatus::invalid_input);  // vectors of the active dimensions only
  ASSERT_EQ(qp.set_dimensions(5, 3), QpStatus::solved);  // unchanged: the matrices stay
  EXPECT_EQ(solve(qp, p), QpStatus::solved);
  ASSERT_EQ(qp.set_dimensions(5, 2), QpStatus::solved);
  EXPECT_EQ(qp.solve(p.g, p.lb, p.ub, p.cl.head(2), p.cu.head(2)), QpStatus::invalid_input);  // set matrices first
  ASSERT_EQ(qp.set_matrices(p.H, p.C.topRows(2)), QpStatus::solved);
  EXPECT_EQ(qp.solve(p.g, p.lb, p.ub, p.cl.head(2), p.cu.head(2)), QpStatus::solved);
  // A given warm start is laid out at the capacity.
  EXPECT_EQ(qp.set_warm_start(VectorXi::Zero(5 + 3)), QpStatus::invalid_input);
  EXPECT_EQ(qp.set_warm_start(VectorXi::Zero(7 + 4)), QpStatus::solved);
}

}  // namespace
