#pragma once
// DenseQp: a dense, strictly convex QP solved by the dual active-set method of Goldfarb and
// Idnani, with the factorisation J = L^-T Q, R updated by Givens rotations. The maths, the
// warm start, the degeneracy handling and the sign conventions are in docs/qp.md.
//
//   min 1/2 z'Hz + g'z   s.t.   lb <= z <= ub,   cl <= C z <= cu
//
// Settings / model / workspace / results as in ProxSuite's dense solver: everything is sized in
// the constructor; set_matrices() (the RTI "preparation"; or set_factored_hessian() with a
// factor U U' = H instead of H, as a Riccati recursion gives it) and solve() (the "feedback")
// then run without touching the heap. The constructor's n and m are a capacity: set_dimensions() lets the
// following problems use only the leading n' <= n variables and m' <= m rows, at the cost of
// that smaller problem (the RTI passes the slacks and rows in use).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string_view>

#include <Eigen/Core>

#include "sightline/core/error.hpp"
#include "sightline/solvers/nlp_problem.hpp"

namespace sightline {

enum class QpStatus {
  solved,             ///< KKT point found to the tolerances (set_matrices: H factorised)
  max_iterations,     ///< DenseQpSettings::max_iterations dual steps taken without convergence
  primal_infeasible,  ///< no z satisfies the constraints (also: some lb > ub or cl > cu)
  not_convex,         ///< H is not positive definite to DenseQpSettings::pivot_tolerance
  invalid_input,      ///< wrong dimensions, non-finite data, or no accepted set_matrices() yet
};

[[nodiscard]] constexpr std::string_view to_string(QpStatus s) noexcept {
  switch (s) {
    case QpStatus::solved: return "solved";
    case QpStatus::max_iterations: return "max_iterations";
    case QpStatus::primal_infeasible: return "primal_infeasible";
    case QpStatus::not_convex: return "not_convex";
    case QpStatus::invalid_input: return "invalid_input";
  }
  return "unknown";
}

/// Where a solve starts its working set of active constraints.
enum class WarmStart {
  cold,      ///< from the unconstrained minimiser -H^-1 g
  previous,  ///< from the active set the previous solve ended with (cold before the first)
  given,     ///< from the set passed to DenseQp::set_warm_start(active_set), on every solve
};

[[nodiscard]] constexpr std::string_view to_string(WarmStart w) noexcept {
  switch (w) {
    case WarmStart::cold: return "cold";
    case WarmStart::previous: return "previous";
    case WarmStart::given: return "given";
  }
  return "unknown";
}

/// Which part of H set_matrices() reads.
enum class HessianTriangle {
  full,   ///< all of H; it must be symmetric to DenseQpSettings::symmetry_tolerance (checked)
  lower,  ///< the lower triangle and the diagonal only, mirrored; the upper triangle is never read
};

struct DenseQpSettings {
  int max_iterations = 0;               // dual steps per solve [-]; 0 = automatic, 10 (n + m) + 10
  double primal_tolerance = 1e-9;       // largest accepted bound or row violation [units of z, C z]
  double dual_tolerance = 1e-9;         // a warm-start multiplier below -this leaves the set [units of g]
  double pivot_tolerance = 1e-12;       // Cholesky pivot of H below this x max diag(H): not_convex [-]
  double dependence_tolerance = 1e-10;  // a normal whose part outside the active span is below this
                                        //   x its size counts as linearly dependent [-]
  double symmetry_tolerance = 1e-10;    // largest |H - H'| accepted, relative to max |H| [-]
  WarmStart warm_start = WarmStart::previous;  // the working set each solve starts from

  void validate() const {
    check::non_negative("DenseQpSettings.max_iterations", static_cast<double>(max_iterations));
    check::positive("DenseQpSettings.primal_tolerance", primal_tolerance);
    check::non_negative("DenseQpSettings.dual_tolerance", dual_tolerance);
    check::in_range("DenseQpSettings.pivot_tolerance", pivot_tolerance, 0.0, 1.0);
    check::positive("DenseQpSettings.pivot_tolerance", pivot_tolerance);
    check::in_range("DenseQpSettings.dependence_tolerance", dependence_tolerance, 0.0, 1.0);
    check::positive("DenseQpSettings.dependence_tolerance", dependence_tolerance);
    check::non_negative("DenseQpSettings.symmetry_tolerance", symmetry_tolerance);
  }
};

/// One solve's outcome. Multipliers follow  H z + g + y_bound + C' y_row = 0  with y >= 0 where
/// the upper side is active, y <= 0 where the lower side is active, y = 0 where inactive
/// (equalities: either sign).
/// Vectors have the capacity's lengths (n, m of the constructor); entries beyond the active
/// dimensions (set_dimensions) are zero.
struct DenseQpResults {
  Eigen::VectorXd z;           // primal solution (last iterate unless solved), n
  Eigen::VectorXd y_bound;     // multipliers of lb <= z <= ub, n
  Eigen::VectorXd y_row;       // multipliers of cl <= C z <= cu, m
  Eigen::VectorXi active_set;  // n + m, bounds then rows (row i at n + i): +1 upper active, -1 lower
                               //   active, 0 not; an active equality shows its multiplier's sign (0 -> -1)
  QpStatus status = QpStatus::invalid_input;
  int iterations = 0;          // dual steps (each adds or drops one constraint) [-]
  int active_set_changes = 0;  // constraints added to or dropped from the starting set [-]
  double objective = std::numeric_limits<double>::quiet_NaN();     // 1/2 z'Hz + g'z
  double primal_residual = std::numeric_limits<double>::infinity();  // max bound/row violation
  double dual_residual = std::numeric_limits<double>::infinity();    // |H z + g + y_b + C'y_r|_inf
  double solve_time_us = 0.0;  // wall time of the last solve() [us]
  double setup_time_us = 0.0;  // wall time of the last set_matrices() [us]
};

class DenseQp {
 public:
  using MatRef = Eigen::Ref<const Eigen::MatrixXd>;
  using VecRef = Eigen::Ref<const Eigen::VectorXd>;
  using IVecRef = Eigen::Ref<const Eigen::VectorXi>;

  /// Allocates everything for n >= 1 variables and m >= 0 general rows; throws InvalidArgument.
  DenseQp(int n, int m, const DenseQpSettings& settings = {})
      : ncap_(n), mcap_(m), n_(n), m_(m), settings_(validated(settings)) {
    if (n < 1) throw InvalidArgument("DenseQp.n", fmt::format("{}", n), "must be >= 1");
    if (m < 0) throw InvalidArgument("DenseQp.m", fmt::format("{}", m), "must be >= 0");
    const int nc = n + m;
    update_max_iterations();
    H_.setZero(n, n);
    Ct_.setZero(n, m);
    row_scale_.setOnes(m);
    g_.setZero(n);
    lo_.setZero(nc);
    hi_.setZero(nc);
    L_.setZero(n, n);
    J0_.setZero(n, n);
    J_.setZero(n, n);
    R_.setZero(n, n);
    z_.setZero(n);
    u_.setZero(n);
    d_.setZero(n);
    r_.setZero(n);
    w_.setZero(n);
    v_.setZero(n);
    step_.setZero(n);
    hz_.setZero(n);
    cz_.setZero(m);
    act_idx_.setZero(n);
    act_side_.setZero(n);
    act_eq_.setZero(n);
    tmp_idx_.setZero(n);
    tmp_side_.setZero(n);
    state_.setZero(nc);
    given_.setZero(nc);
    results_.z.setZero(n);
    results_.y_bound.setZero(n);
    results_.y_row.setZero(m);
    results_.active_set.setZero(nc);
  }

  /// Active dimensions of the next problems: n in [1, capacity n] variables and m in
  /// [0, capacity m] rows. Nothing is allocated. When they change, the matrices must be set
  /// again; the working set keeps the bounds j < n and rows i < m it had (WarmStart::previous).
  /// invalid_input (and nothing changes) when out of range.
  QpStatus set_dimensions(int n, int m) {
    if (n < 1 || n > ncap_ || m < 0 || m > mcap_) return QpStatus::invalid_input;
    if (n == n_ && m == m_) return QpStatus::solved;
    for (int j = 0; j < q_; ++j) state_[act_idx_[j]] = 0;
    int q = 0;
    for (int j = 0; j < q_; ++j) {
      const int k = act_idx_[j];
      const int kn = k < n_ ? (k < n ? k : -1) : (k - n_ < m ? n + (k - n_) : -1);
      if (kn < 0) continue;
      act_idx_[q] = kn;
      act_side_[q] = act_side_[j];
      act_eq_[q] = act_eq_[j];
      u_[q] = u_[j];
      state_[kn] = act_side_[j];
      ++q;
    }
    q_ = q;
    n_ = n;
    m_ = m;
    update_max_iterations();
    matrix_status_ = QpStatus::invalid_input;
    factor_is_given_ = false;
    factored_ = false;
    j0_valid_ = false;
    listed_ready_ = false;
    return QpStatus::solved;
  }

  /// Preparation: stores and factorises H = L L' and C, then refactorises the working set the
  /// next solve will start from. solved on success; not_convex when the Cholesky fails;
  /// invalid_input on wrong dimensions (H n x n, C m x n in the active dimensions), non-finite
  /// entries or asymmetric H. With HessianTriangle::lower only H's lower triangle is read (and
  /// checked), as LAPACK's uplo = 'L': for a caller that builds H symmetric, it saves the
  /// symmetry check's strided pass over the upper triangle; the results are bitwise the same.
  /// Pass column-major storage (MatrixXd, fixed-size matrices, blocks): anything else makes
  /// Eigen::Ref build a temporary, which allocates.
  QpStatus set_matrices(const MatRef& H, const MatRef& C, HessianTriangle part = HessianTriangle::full) {
    const auto t0 = std::chrono::steady_clock::now();
    return finish_preparation(load_matrices(H, C, part), t0);
  }

  /// Preparation with H given by a factor instead of as a matrix: H = U U' with U upper
  /// triangular (only U's upper triangle and diagonal are read). That is the factor a backward
  /// Riccati recursion gives a condensed optimal-control Hessian (Condenser::form_factor) in
  /// O(N^2) instead of the O(N^3) Cholesky of set_matrices(); the solve is otherwise the same
  /// method (docs/qp.md). U is checked finite (an entry whose square overflows counts as
  /// not finite: H would not be representable), and for U(j,j) > 0 with U(j,j)^2 above
  /// pivot_tolerance x max diag(H) (not_convex otherwise: the pivot test of set_matrices()'s
  /// Cholesky, in the reverse order); that U is a factor of the H meant is the caller's part.
  /// Same storage rule as set_matrices().
  QpStatus set_factored_hessian(const MatRef& U, const MatRef& C) {
    const auto t0 = std::chrono::steady_clock::now();
    return finish_preparation(load_factor(U, C), t0);
  }

  /// Feedback: solves with the stored matrices (vectors of the active dimensions). Bounds with |value| >= kInf are absent; a
  /// present lb > ub or cl > cu gives primal_infeasible, a NaN anywhere or an infinite g
  /// invalid_input. The outcome is in results().
  QpStatus solve(const VecRef& g, const VecRef& lb, const VecRef& ub, const VecRef& cl,
                 const VecRef& cu) {
    const auto t0 = std::chrono::steady_clock::now();
    results_.iterations = 0;
    results_.active_set_changes = 0;
    QpStatus status = load_vectors(g, lb, ub, cl, cu);
    if (status == QpStatus::solved) {
      switch (settings_.warm_start) {
        case WarmStart::cold: clear_active(); break;
        case WarmStart::previous: break;  // the factorisation already holds the last active set
        case WarmStart::given:
          if (!factor_is_given_) factor_given();
          break;
      }
      status = run();
      if (results_.active_set_changes > 0) factor_is_given_ = false;
      extract_results(status);
    } else {
      results_.status = status;
      results_.z.setZero();
      results_.y_bound.setZero();
      results_.y_row.setZero();
      results_.active_set.setZero();
      results_.objective = std::numeric_limits<double>::quiet_NaN();
      results_.primal_residual = std::numeric_limits<double>::infinity();
      results_.dual_residual = std::numeric_limits<double>::infinity();
    }
    results_.solve_time_us = elapsed_us(t0);
    return status;
  }

  /// Switches to WarmStart::given with this set (capacity n + m entries in {-1, 0, +1}, bounds
  /// then rows, as in DenseQpResults::active_set) and factorises it now if the matrices are set.
  /// invalid_input (and nothing changes) on a wrong length or value.
  QpStatus set_warm_start(const IVecRef& active_set) {
    if (active_set.size() != ncap_ + mcap_) return QpStatus::invalid_input;
    for (Eigen::Index k = 0; k < active_set.size(); ++k)
      if (active_set[k] < -1 || active_set[k] > 1) return QpStatus::invalid_input;
    given_ = active_set;
    settings_.warm_start = WarmStart::given;
    factor_is_given_ = false;
    if (matrix_status_ == QpStatus::solved) factor_given();
    return QpStatus::solved;
  }

  /// Chooses the warm-start mode for the following solves (the given set is kept).
  void set_warm_start(WarmStart mode) noexcept { settings_.warm_start = mode; }

  /// Forgets the previous and the given active set: the next solve starts cold.
  void reset() {
    clear_active();
    given_.setZero();
    factor_is_given_ = true;  // the empty set is now both the current and the given one
  }

  [[nodiscard]] const DenseQpResults& results() const noexcept { return results_; }
  [[nodiscard]] const DenseQpSettings& settings() const noexcept { return settings_; }
  /// Active dimensions (set_dimensions; the capacity until then).
  [[nodiscard]] int num_variables() const noexcept { return n_; }
  [[nodiscard]] int num_rows() const noexcept { return m_; }
  [[nodiscard]] int capacity_variables() const noexcept { return ncap_; }
  [[nodiscard]] int capacity_rows() const noexcept { return mcap_; }
  /// Number of constraints in the current working set (the factorised one).
  [[nodiscard]] int working_set_size() const noexcept { return q_; }

 private:
  static const DenseQpSettings& validated(const DenseQpSettings& settings) {
    settings.validate();
    return settings;
  }
  void update_max_iterations() {
    max_iterations_ = settings_.max_iterations > 0 ? settings_.max_iterations : 10 * (n_ + m_) + 10;
  }
  // The active parts of the capacity-sized storage.
  auto Hm() { return H_.topLeftCorner(n_, n_); }
  auto Hm() const { return H_.topLeftCorner(n_, n_); }
  auto Ctm() { return Ct_.topLeftCorner(n_, m_); }
  auto Ctm() const { return Ct_.topLeftCorner(n_, m_); }
  auto Lm() { return L_.topLeftCorner(n_, n_); }
  auto J0m() { return J0_.topLeftCorner(n_, n_); }
  auto Jm() { return J_.topLeftCorner(n_, n_); }
  auto Jm() const { return J_.topLeftCorner(n_, n_); }

  static double elapsed_us(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  }

  // After the matrices are loaded: the working set the next solve starts from.
  QpStatus finish_preparation(QpStatus status, std::chrono::steady_clock::time_point t0) {
    matrix_status_ = status;
    if (status == QpStatus::solved) {
      switch (settings_.warm_start) {
        case WarmStart::cold: clear_active(); break;
        case WarmStart::previous: refactor_current(); break;
        case WarmStart::given: factor_given(); break;
      }
      // The state-independent half of the warm-start check (V = L^-1 N, chol(V'V)) belongs
      // to the preparation: the next solve only does the g-dependent part.
      if (!factored_) prepare_listed_normals();
    }
    results_.setup_time_us = elapsed_us(t0);
    return status;
  }

  // ---- model ----
  QpStatus load_matrices(const MatRef& H, const MatRef& C, HessianTriangle part) {
    upper_factor_ = false;
    if (H.rows() != n_ || H.cols() != n_ || C.rows() != m_ || C.cols() != n_)
      return QpStatus::invalid_input;
    // Finiteness by x * 0 (NaN exactly for inf and NaN), summed.
    if (C.rows() > 0 && std::isnan((C.array() * 0.0).sum())) return QpStatus::invalid_input;
    auto Hs = Hm();
    if (part == HessianTriangle::lower) {
      // Columns of the lower triangle (contiguous), checked as copied, then mirrored.
      double poison = 0.0;
      for (int j = 0; j < n_; ++j) {
        Hs.col(j).tail(n_ - j) = H.col(j).tail(n_ - j);
        poison += (Hs.col(j).tail(n_ - j).array() * 0.0).sum();
      }
      if (std::isnan(poison)) return QpStatus::invalid_input;
      for (int j = 1; j < n_; ++j)
        for (int i = 0; i < j; ++i) Hs(i, j) = Hs(j, i);
      return load_constraints_and_factor(C);
    }
    Hs = H;
    // One pass over the pairs (i, j), (j, i) of the copy: finiteness, largest entry, asymmetry.
    double hmax = 0.0;
    double poison = 0.0;
    double asym = 0.0;
    for (int j = 0; j < n_; ++j) {
      const double* col = Hs.col(j).data();
      poison += col[j] * 0.0;
      hmax = std::max(hmax, std::abs(col[j]));
      for (int i = j + 1; i < n_; ++i) {
        const double a = col[i];
        const double b = Hs(j, i);
        poison += a * 0.0 + b * 0.0;
        hmax = std::max(hmax, std::max(std::abs(a), std::abs(b)));
        asym = std::max(asym, std::abs(a - b));
      }
    }
    if (std::isnan(poison)) return QpStatus::invalid_input;
    if (asym > settings_.symmetry_tolerance * hmax) return QpStatus::invalid_input;
    return load_constraints_and_factor(C);
  }

  // After H_ holds the checked, symmetric H: C (checked finite by the caller), row scales, L.
  QpStatus load_constraints_and_factor(const MatRef& C) {
    load_constraints(C);
    if (!cholesky()) return QpStatus::not_convex;
    return QpStatus::solved;
  }

  void load_constraints(const MatRef& C) {
    Ctm() = C.transpose();
    for (int i = 0; i < m_; ++i) {
      const double norm = Ctm().col(i).norm();
      row_scale_[i] = norm > 0.0 ? 1.0 / norm : 1.0;  // rank violations by distance, not value
    }
    j0_valid_ = false;  // built on demand (ensure_factor): most warm-started solves never need it
    factored_ = false;
    listed_ready_ = false;
  }

  // set_factored_hessian(): U's upper triangle into L_'s (checked as copied), C, the pivot test.
  QpStatus load_factor(const MatRef& U, const MatRef& C) {
    upper_factor_ = true;
    if (U.rows() != n_ || U.cols() != n_ || C.rows() != m_ || C.cols() != n_)
      return QpStatus::invalid_input;
    if (C.rows() > 0 && std::isnan((C.array() * 0.0).sum())) return QpStatus::invalid_input;
    auto F = Lm();
    // One pass by columns (contiguous, vectorised): the copy and diag(H)_i = |row i of U|^2,
    // which is finite exactly when row i is finite (and H representable: |U_ij| < 1e154).
    double* diag = hz_.data();
    std::fill(diag, diag + n_, 0.0);
    for (int j = 0; j < n_; ++j) {
      const double* src = U.col(j).data();
      double* dst = F.col(j).data();
      for (int i = 0; i <= j; ++i) {
        const double v = src[i];
        dst[i] = v;
        diag[i] += v * v;
      }
    }
    if (!hz_.head(n_).allFinite()) return QpStatus::invalid_input;
    load_constraints(C);
    const double dmax = hz_.head(n_).maxCoeff();
    if (!(dmax > 0.0)) return QpStatus::not_convex;
    const double tol = settings_.pivot_tolerance * dmax;
    for (int j = 0; j < n_; ++j)
      if (!(F(j, j) > 0.0 && F(j, j) * F(j, j) > tol)) return QpStatus::not_convex;
    return QpStatus::solved;
  }

  // J0 = L^-T. X = L^-1 (lower) is built in J_'s storage (every set_matrices path rewrites J_
  // afterwards) one column at a time from the last: with L = [l 0; c L2],
  // X(k+1:, k) = -L2^-1 c / l, and L2^-1 is the trailing block already built (one
  // triangular matrix-vector product per column instead of n triangular solves).
  // With an upper factor U (set_factored_hessian), X = U^-1 (upper) from the first column:
  // with U = [U1 c; 0 u], X(:k, k) = -U1^-1 c / u.
  void invert_factor() {
    auto X = Jm();
    auto L = Lm();
    if (upper_factor_) {
      for (int k = 0; k < n_; ++k) {
        const double inv = 1.0 / L(k, k);
        X.col(k).tail(n_ - k - 1).setZero();
        X(k, k) = inv;
        if (k > 0) {
          auto col = X.col(k).head(k);
          col.noalias() = X.topLeftCorner(k, k).template triangularView<Eigen::Upper>() * L.col(k).head(k);
          col *= -inv;
        }
      }
      J0m() = X.transpose();
      return;
    }
    for (int k = n_ - 1; k >= 0; --k) {
      const double inv = 1.0 / L(k, k);
      const int t = n_ - k - 1;
      X.col(k).head(k).setZero();
      X(k, k) = inv;
      if (t > 0) {
        auto col = X.col(k).tail(t);
        col.noalias() = X.bottomRightCorner(t, t).template triangularView<Eigen::Lower>() * L.col(k).tail(t);
        col *= -inv;
      }
    }
    J0m() = X.transpose();
  }

  // Left-looking Cholesky of H_ into the lower triangle of L_ (level-2 only: no blocking buffers).
  bool cholesky() {
    auto H = Hm();
    auto L = Lm();
    const double dmax = H.diagonal().maxCoeff();
    if (!(dmax > 0.0)) return false;
    const double tol = settings_.pivot_tolerance * dmax;
    for (int j = 0; j < n_; ++j) {
      auto col = L.col(j).tail(n_ - j);
      col = H.col(j).tail(n_ - j);
      if (j > 0) col.noalias() -= L.block(j, 0, n_ - j, j) * L.row(j).head(j).transpose();
      if (!(col[0] > tol)) return false;
      col[0] = std::sqrt(col[0]);
      col.tail(n_ - j - 1) /= col[0];
    }
    return true;
  }

  // v <- F^-1 v and v <- F^-T v for the factor F of H = F F' (L, or U after set_factored_hessian).
  template <class V>
  void solve_factor(V&& v) {
    if (upper_factor_)
      Lm().template triangularView<Eigen::Upper>().solveInPlace(v);
    else
      Lm().template triangularView<Eigen::Lower>().solveInPlace(v);
  }
  template <class V>
  void solve_factor_transposed(V&& v) {
    if (upper_factor_)
      Lm().transpose().template triangularView<Eigen::Lower>().solveInPlace(v);
    else
      Lm().transpose().template triangularView<Eigen::Upper>().solveInPlace(v);
  }

  QpStatus load_vectors(const VecRef& g, const VecRef& lb, const VecRef& ub, const VecRef& cl,
                        const VecRef& cu) {
    if (matrix_status_ != QpStatus::solved)
      return matrix_status_ == QpStatus::not_convex ? QpStatus::not_convex : QpStatus::invalid_input;
    if (g.size() != n_ || lb.size() != n_ || ub.size() != n_ || cl.size() != m_ || cu.size() != m_)
      return QpStatus::invalid_input;
    if (!g.allFinite()) return QpStatus::invalid_input;
    bool crossed = false;
    const auto load = [&](double l, double u, int k) {
      if (std::isnan(l) || std::isnan(u)) return false;
      // Absent sides become +-inf, so that no test below ever sees them as violated.
      lo_[k] = std::abs(l) < kInf ? l : -std::numeric_limits<double>::infinity();
      hi_[k] = std::abs(u) < kInf ? u : std::numeric_limits<double>::infinity();
      crossed = crossed || lo_[k] > hi_[k];
      return true;
    };
    for (int j = 0; j < n_; ++j)
      if (!load(lb[j], ub[j], j)) return QpStatus::invalid_input;
    for (int i = 0; i < m_; ++i)
      if (!load(cl[i], cu[i], n_ + i)) return QpStatus::invalid_input;
    if (crossed) return QpStatus::primal_infeasible;
    g_.head(n_) = g;
    return QpStatus::solved;
  }

  // ---- constraints: k < n is the bound on z_k, k >= n the row k - n. In the GI form every
  // active constraint reads  n_k' z >= b_k  with n_k = -side a_k, b_k = lo (side -1) or -hi (+1).
  [[nodiscard]] double value(int k) const {
    return k < n_ ? z_[k] : Ctm().col(k - n_).dot(z_.head(n_));
  }
  [[nodiscard]] double rhs(int k, int side) const { return side < 0 ? lo_[k] : -hi_[k]; }
  [[nodiscard]] bool is_equality(int k) const { return lo_[k] == hi_[k]; }

  // d = J' n_k: the new normal in the J basis; d1 = d.head(q) lies in the active span.
  void compute_d(int k, int side) {
    auto d = d_.head(n_);
    if (k < n_)
      d = Jm().row(k).transpose();
    else
      d.noalias() = Jm().transpose() * Ctm().col(k - n_);
    if (side > 0) d = -d;
  }
  [[nodiscard]] double free_part_sq() const {
    return q_ < n_ ? d_.segment(q_, n_ - q_).squaredNorm() : 0.0;
  }
  [[nodiscard]] bool independent(double free_sq) const {
    const double tol = settings_.dependence_tolerance;
    return free_sq > tol * tol * d_.head(n_).squaredNorm();
  }

  // (b != 0.) Where a^2 + b^2 is subnormal or overflows, i.e. a and b both below about
  // 1e-145 or one above 1e145 (the inverse of a well-conditioned banded factor has entries
  // decaying far below that: J = L^-T Q for H tridiagonal, say), it is scaled first: otherwise
  // h loses digits (or is 0: c and s NaN) and the rotation is not orthogonal.
  static void givens(double a, double b, double& c, double& s, double& h) {
    const double h2 = a * a + b * b;
    if (h2 > 1e-290 && h2 < 1e290) {
      h = std::sqrt(h2);
    } else {
      const double m = std::max(std::abs(a), std::abs(b));
      const double ar = a / m, br = b / m;
      h = m * std::sqrt(ar * ar + br * br);
    }
    c = a / h;
    s = b / h;
  }
  // (x, y) <- (c x + s y, c y - s x) on columns a and b of J.
  void rotate_j(int a, int b, double c, double s) {
    double* x = J_.col(a).data();
    double* y = J_.col(b).data();
    for (int i = 0; i < n_; ++i) {
      const double xi = x[i];
      const double yi = y[i];
      x[i] = c * xi + s * yi;
      y[i] = c * yi - s * xi;
    }
  }

  // Appends constraint k (d_ = J' n_k must be current and independent) to the working set.
  void add_active(int k, int side, double multiplier, bool equality) {
    double c = 1.0;
    double s = 0.0;
    double h = 0.0;
    for (int j = n_ - 1; j > q_; --j) {  // zero d below position q, rotating J alike
      if (d_[j] == 0.0) continue;
      givens(d_[j - 1], d_[j], c, s, h);
      d_[j - 1] = h;
      d_[j] = 0.0;
      rotate_j(j - 1, j, c, s);
    }
    R_.col(q_).head(q_ + 1) = d_.head(q_ + 1);
    listed_ready_ = false;
    act_idx_[q_] = k;
    act_side_[q_] = side;
    act_eq_[q_] = equality ? 1 : 0;
    u_[q_] = multiplier;
    state_[k] = side;
    ++q_;
  }

  // Removes the working-set entry at position l and restores R to upper triangular.
  void drop_active(int l) {
    const int q = q_;
    state_[act_idx_[l]] = 0;
    listed_ready_ = false;
    for (int j = l; j < q - 1; ++j) {
      act_idx_[j] = act_idx_[j + 1];
      act_side_[j] = act_side_[j + 1];
      act_eq_[j] = act_eq_[j + 1];
      u_[j] = u_[j + 1];
      R_.col(j).head(j + 2) = R_.col(j + 1).head(j + 2);
    }
    double c = 1.0;
    double s = 0.0;
    double h = 0.0;
    for (int j = l; j < q - 1; ++j) {  // R is Hessenberg from column l: zero its subdiagonal
      if (R_(j + 1, j) == 0.0) continue;
      givens(R_(j, j), R_(j + 1, j), c, s, h);
      R_(j, j) = h;
      R_(j + 1, j) = 0.0;
      for (int col = j + 1; col < q - 1; ++col) {
        const double x = R_(j, col);
        const double y = R_(j + 1, col);
        R_(j, col) = c * x + s * y;
        R_(j + 1, col) = c * y - s * x;
      }
      rotate_j(j, j + 1, c, s);
    }
    --q_;
  }

  void clear_active() {
    for (int j = 0; j < q_; ++j) state_[act_idx_[j]] = 0;
    q_ = 0;
    factored_ = false;  // J = J0, built when needed
    factor_is_given_ = false;
    listed_ready_ = false;
  }

  // The working set stays as it is, in the same order, for new matrices; its factorisation is
  // rebuilt only if the solve needs it (ensure_factor, which leaves out constraints that have
  // become dependent).
  void refactor_current() {
    factored_ = false;
    factor_is_given_ = false;
  }

  // J = L^-T Q and R for the listed working set, from scratch, if they are not current.
  void ensure_factor() {
    if (factored_) return;
    if (!j0_valid_) {
      invert_factor();
      j0_valid_ = true;
    }
    const int q = q_;
    tmp_idx_.head(q) = act_idx_.head(q);
    tmp_side_.head(q) = act_side_.head(q);
    for (int j = 0; j < q; ++j) state_[act_idx_[j]] = 0;
    q_ = 0;
    Jm() = J0m();  // overwrites V (prepare_listed_normals)
    listed_ready_ = false;
    factored_ = true;
    for (int j = 0; j < q; ++j) try_add(tmp_idx_[j], tmp_side_[j]);
  }

  // Removes entry l of a working set that is not factorised (the list only).
  void drop_listed(int l) {
    state_[act_idx_[l]] = 0;
    listed_ready_ = false;
    for (int j = l; j < q_ - 1; ++j) {
      act_idx_[j] = act_idx_[j + 1];
      act_side_[j] = act_side_[j + 1];
      act_eq_[j] = act_eq_[j + 1];
      u_[j] = u_[j + 1];
    }
    --q_;
  }

  // The warm start's common case without J: the listed set (all inequalities and equalities of
  // the QP in it, independent) held as equalities, through the Cholesky factor alone,
  //   V = L^-1 N, y = L^-1 g, (V'V) u = b + V'y, z = L^-T (V u - y),
  // is already optimal: no multiplier clearly negative, no constraint violated. false leaves the
  // decision to the full method (which needs J). Costs O(n^2 q) instead of O(n^3), of which
  // V and the Cholesky factor of V'V do not depend on g: prepare_listed_normals() builds them
  // in set_matrices(), and they stay valid until the list, L or J's storage changes.
  bool solved_without_factor() {
    for (int k = 0; k < n_ + m_; ++k)
      if (state_[k] == 0 && is_equality(k)) return false;  // step 2 of run() would add it
    if (!listed_ready_) prepare_listed_normals();
    if (!listed_independent_) return false;
    const int q = q_;
    auto y = w_.head(n_);
    y = g_.head(n_);
    solve_factor(y);
    const auto V = J_.topLeftCorner(n_, q);
    const auto W = R_.topLeftCorner(q, q);
    for (int j = 0; j < q; ++j) u_[j] = rhs(act_idx_[j], act_side_[j]) + V.col(j).dot(y);
    if (q > 0) {
      const auto Wl = W.template triangularView<Eigen::Lower>();
      Wl.solveInPlace(u_.head(q));
      Wl.transpose().solveInPlace(u_.head(q));
    }
    for (int j = 0; j < q; ++j)
      if (act_eq_[j] == 0 && u_[j] < -settings_.dual_tolerance) return false;
    auto z = z_.head(n_);
    if (q > 0) {
      z.noalias() = V * u_.head(q);
      z -= y;
    } else {
      z = -y;
    }
    solve_factor_transposed(z);
    clamp_multipliers();
    int p = -1;
    int side = 0;
    return !most_violated(p, side);
  }

  // V = L^-1 N for the listed (not factorised) working set, in J's storage (J is not current),
  // and the Cholesky factor of W = V'V in R's (lower). The pivot is the part of v_j outside
  // the span of the earlier ones: the same independence test as try_add. Sets
  // listed_independent_ (false: the listed normals are dependent, the full method decides).
  void prepare_listed_normals() {
    listed_ready_ = true;
    listed_independent_ = false;
    const int q = q_;
    const auto L = Lm();
    auto V = J_.topLeftCorner(n_, q);
    for (int j = 0; j < q; ++j) {
      auto v = V.col(j);
      const int k = act_idx_[j];
      const double sign = act_side_[j] < 0 ? 1.0 : -1.0;  // n_k = -side a_k
      if (k < n_) {
        v.setZero();
        v[k] = sign;
        if (!upper_factor_) {
          // L^-1 e_k is zero above k: solve with the trailing block only (the RTI's bounds are
          // mostly the slacks, the last variables).
          L.bottomRightCorner(n_ - k, n_ - k).template triangularView<Eigen::Lower>().solveInPlace(v.tail(n_ - k));
        } else if (L.col(k).head(k).isZero(0.0)) {
          v[k] /= L(k, k);  // U^-1 e_k = e_k / U(k,k) (a slack: nothing couples it to earlier variables)
        } else {
          // U^-1 e_k is zero below k.
          L.topLeftCorner(k + 1, k + 1).template triangularView<Eigen::Upper>().solveInPlace(v.head(k + 1));
        }
      } else {
        v = sign * Ctm().col(k - n_);
        solve_factor(v);
      }
    }
    auto W = R_.topLeftCorner(q, q);
    const double tol = settings_.dependence_tolerance;
    for (int j = 0; j < q; ++j) {
      const auto vj = V.col(j);
      for (int i = j; i < q; ++i) W(i, j) = V.col(i).dot(vj);
      const double size_sq = W(j, j);
      double piv = size_sq - W.row(j).head(j).squaredNorm();
      if (!(piv > tol * tol * size_sq)) return;
      piv = std::sqrt(piv);
      W(j, j) = piv;
      for (int i = j + 1; i < q; ++i) W(i, j) = (W(i, j) - W.row(i).head(j).dot(W.row(j).head(j))) / piv;
    }
    listed_independent_ = true;
  }

  void factor_given() {
    clear_active();
    ensure_factor();
    for (int j = 0; j < n_; ++j)
      if (given_[j] != 0) try_add(j, given_[j]);
    for (int i = 0; i < m_; ++i)
      if (given_[ncap_ + i] != 0) try_add(n_ + i, given_[ncap_ + i]);
    factor_is_given_ = true;
  }

  bool try_add(int k, int side) {
    compute_d(k, side);
    if (!independent(free_part_sq())) return false;
    add_active(k, side, 0.0, false);
    return true;
  }

  // z and u from scratch for the working set held as equalities:
  //   z = J1 R^-T b - J2 J2' g,   u = R^-1 (R^-T b + J1' g).
  void recompute_primal_dual() {
    const int q = q_;
    const int f = n_ - q;
    auto z = z_.head(n_);
    w_.head(n_).noalias() = Jm().transpose() * g_.head(n_);
    if (q > 0) {
      for (int j = 0; j < q; ++j) v_[j] = rhs(act_idx_[j], act_side_[j]);
      const auto R1 = R_.topLeftCorner(q, q);
      R1.transpose().triangularView<Eigen::Lower>().solveInPlace(v_.head(q));
      z.noalias() = Jm().leftCols(q) * v_.head(q);
      u_.head(q) = v_.head(q) + w_.head(q);
      R1.triangularView<Eigen::Upper>().solveInPlace(u_.head(q));
    } else {
      z.setZero();
    }
    if (f > 0) z.noalias() -= Jm().rightCols(f) * w_.segment(q, f);
  }
  void clamp_multipliers() {
    for (int j = 0; j < q_; ++j)
      if (act_eq_[j] == 0) u_[j] = std::max(u_[j], 0.0);
  }

  // Most violated constraint outside the working set, by distance to its bound; false if none
  // is violated by more than primal_tolerance.
  bool most_violated(int& p, int& side) {
    if (m_ > 0) cz_.head(m_).noalias() = Ctm().transpose() * z_.head(n_);
    const double tol = settings_.primal_tolerance;
    double best = 0.0;
    p = -1;
    const auto consider = [&](int k, double val, double scale) {
      if (state_[k] != 0) return;
      const double below = lo_[k] - val;
      const double above = val - hi_[k];
      if (below > tol && below * scale > best) {
        best = below * scale;
        p = k;
        side = -1;
      } else if (above > tol && above * scale > best) {
        best = above * scale;
        p = k;
        side = 1;
      }
    };
    for (int j = 0; j < n_; ++j) consider(j, z_[j], 1.0);
    for (int i = 0; i < m_; ++i) consider(n_ + i, cz_[i], row_scale_[i]);
    return p >= 0;
  }

  // ---- the dual active-set method ----
  QpStatus run() {
    int& iterations = results_.iterations;
    int& changes = results_.active_set_changes;

    // 1. The starting set loses sides that are now absent and learns which entries are equalities.
    for (int j = q_ - 1; j >= 0; --j) {
      const int k = act_idx_[j];
      if (!std::isfinite(act_side_[j] < 0 ? lo_[k] : hi_[k])) {
        if (factored_)
          drop_active(j);
        else
          drop_listed(j);
        ++changes;
      } else {
        act_eq_[j] = is_equality(k) ? 1 : 0;
      }
    }
    if (!factored_ && solved_without_factor()) return QpStatus::solved;
    ensure_factor();
    // 2. Equalities join it (a dependent one is left to the dual steps, which prove it
    //    consistent or the QP infeasible).
    for (int k = 0; k < n_ + m_; ++k) {
      if (state_[k] != 0 || !is_equality(k)) continue;
      compute_d(k, -1);
      if (!independent(free_part_sq())) continue;
      add_active(k, -1, 0.0, true);
      ++changes;
    }
    // 3. Minimise on the set as equalities; while an inequality's multiplier is clearly
    //    negative, drop the worst. What remains is dual feasible: a valid start for the method.
    for (;;) {
      recompute_primal_dual();
      int worst = -1;
      double lowest = -settings_.dual_tolerance;
      for (int j = 0; j < q_; ++j) {
        if (act_eq_[j] == 0 && u_[j] < lowest) {
          lowest = u_[j];
          worst = j;
        }
      }
      if (worst < 0) break;
      drop_active(worst);
      ++changes;
      ++iterations;
    }
    clamp_multipliers();

    // 4. Dual steps: add the most violated constraint p, dropping blocking ones on the way.
    const double inf = std::numeric_limits<double>::infinity();
    bool fresh = true;  // z, u recomputed from the factorisation since the last step
    for (;;) {
      int p = -1;
      int side = 0;
      if (!most_violated(p, side)) {
        if (fresh) return QpStatus::solved;
        // Steps update z and u incrementally; confirm on values recomputed from the factors.
        recompute_primal_dual();
        clamp_multipliers();
        fresh = true;
        continue;
      }
      fresh = false;
      double up = 0.0;  // multiplier p has gathered so far
      for (;;) {
        if (iterations >= max_iterations_) return QpStatus::max_iterations;
        ++iterations;
        compute_d(p, side);
        const int q = q_;
        const double free_sq = free_part_sq();
        if (q > 0) {
          r_.head(q) = d_.head(q);  // dual direction r = R^-1 d1
          R_.topLeftCorner(q, q).triangularView<Eigen::Upper>().solveInPlace(r_.head(q));
        }
        int block = -1;  // first inequality whose multiplier reaches zero along the step
        double t1 = inf;
        for (int j = 0; j < q; ++j) {
          if (act_eq_[j] == 0 && r_[j] > 0.0) {
            const double t = std::max(u_[j], 0.0) / r_[j];
            if (t < t1) {
              t1 = t;
              block = j;
            }
          }
        }
        if (!independent(free_sq)) {
          // No primal direction: p is a combination of active normals. Only a dual step
          // remains; if nothing can block it, p can never be satisfied.
          if (block < 0) return QpStatus::primal_infeasible;
          u_.head(q) -= t1 * r_.head(q);
          up += t1;
          drop_active(block);
          ++changes;
          continue;
        }
        step_.head(n_).noalias() = Jm().rightCols(n_ - q) * d_.segment(q, n_ - q);
        const double slack = side < 0 ? value(p) - lo_[p] : hi_[p] - value(p);
        const double t2 = std::max(-slack / free_sq, 0.0);  // full step: p becomes active
        const double t = std::min(t1, t2);
        z_.head(n_) += t * step_.head(n_);
        if (q > 0) u_.head(q) -= t * r_.head(q);
        up += t;
        if (t2 <= t1) {
          add_active(p, side, up, is_equality(p));
          ++changes;
          break;
        }
        drop_active(block);
        ++changes;
      }
    }
  }

  void extract_results(QpStatus status) {
    DenseQpResults& res = results_;
    res.status = status;
    const auto z = z_.head(n_);
    auto hz = hz_.head(n_);
    res.z.setZero();
    res.z.head(n_) = z;
    res.y_bound.setZero();
    res.y_row.setZero();
    res.active_set.setZero();
    if (upper_factor_) {  // H z = U (U' z)
      auto t = v_.head(n_);
      t.noalias() = Lm().transpose().template triangularView<Eigen::Lower>() * z;
      hz.noalias() = Lm().template triangularView<Eigen::Upper>() * t;
    } else {
      hz.noalias() = Hm() * z;
    }
    res.objective = 0.5 * z.dot(hz) + g_.head(n_).dot(z);
    hz += g_.head(n_);  // from here on: the stationarity residual
    for (int j = 0; j < q_; ++j) {
      const int k = act_idx_[j];
      const double y = act_side_[j] * u_[j];
      if (k < n_) {
        res.y_bound[k] = y;
        hz[k] += y;
      } else {
        res.y_row[k - n_] = y;
        hz += y * Ctm().col(k - n_);
      }
      res.active_set[k < n_ ? k : ncap_ + (k - n_)] = act_eq_[j] != 0 ? (y > 0.0 ? 1 : -1) : act_side_[j];
    }
    res.dual_residual = hz.lpNorm<Eigen::Infinity>();
    // A solved run ends on a violation check of this very z, which left C z in cz_.
    if (m_ > 0 && status != QpStatus::solved) cz_.head(m_).noalias() = Ctm().transpose() * z;
    double viol = 0.0;
    for (int k = 0; k < n_ + m_; ++k) {
      const double val = k < n_ ? z_[k] : cz_[k - n_];
      viol = std::max({viol, lo_[k] - val, val - hi_[k]});
    }
    res.primal_residual = viol;
  }

  // sizes and settings
  int ncap_;  // capacity
  int mcap_;
  int n_;     // active dimensions
  int m_;
  DenseQpSettings settings_;
  int max_iterations_ = 0;
  QpStatus matrix_status_ = QpStatus::invalid_input;  // of the last set_matrices()
  bool factor_is_given_ = true;  // the working set is exactly the factorised given set
  bool j0_valid_ = false;        // J0 = L^-T is built for the current matrices
  bool upper_factor_ = false;    // L_ holds U with H = U U' (set_factored_hessian), not L; H_ unused
  bool factored_ = false;        // J and R are those of the listed working set
  bool listed_ready_ = false;    // V and chol(V'V) of the listed set are in J_ and R_
  bool listed_independent_ = false;  // ... and the listed normals passed the independence test

  // model
  // Storage has the capacity's size; the active problem is its leading part (Hm(), Ctm(), ...).
  Eigen::MatrixXd H_;          // n x n
  Eigen::MatrixXd Ct_;         // C', n x m: rows of C as contiguous columns
  Eigen::VectorXd row_scale_;  // 1 / |C_i|
  Eigen::VectorXd g_;
  Eigen::VectorXd lo_;  // lb then cl, absent sides -inf
  Eigen::VectorXd hi_;  // ub then cu, absent sides +inf

  // workspace
  Eigen::MatrixXd L_;   // factor of H: Cholesky L (lower, H = L L'), or U (upper, H = U U')
  Eigen::MatrixXd J0_;  // L^-T (U^-T)
  Eigen::MatrixXd J_;   // L^-T Q; its first q columns span the active normals
  Eigen::MatrixXd R_;   // J1' N = R, upper triangular q x q
  Eigen::VectorXd z_, u_, d_, r_, w_, v_, step_, hz_, cz_;
  Eigen::VectorXi act_idx_, act_side_, act_eq_;  // working set, in factorisation order
  Eigen::VectorXi tmp_idx_, tmp_side_;
  Eigen::VectorXi state_;  // per constraint: side if in the working set, else 0
  Eigen::VectorXi given_;  // the WarmStart::given set
  int q_ = 0;

  DenseQpResults results_;
};

}  // namespace sightline
