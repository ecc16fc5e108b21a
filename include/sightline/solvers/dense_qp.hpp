#pragma once
// DenseQp: a dense, strictly convex QP solved by the dual active-set method of Goldfarb and
// Idnani. The dual steps run on the active normals in the factor's coordinates, V = L^-1 N,
// and the Cholesky factor of V'V (O(n^2 + nq) per step) while that set is well conditioned,
// and otherwise on the orthogonal form J = L^-T Q, R updated by Givens rotations. The maths,
// the two forms, the warm start, the degeneracy handling and the sign conventions are in
// docs/qp.md.
//
//   min 1/2 z'Hz + g'z   s.t.   lb <= z <= ub,   cl <= C z <= cu
//
// Settings / model / workspace / results as in ProxSuite's dense solver: everything is sized in
// the constructor; set_matrices() (the RTI "preparation"; or set_factored_hessian() with a
// factor U U' = H instead of H, as a Riccati recursion gives it) and solve() (the "feedback")
// then run without touching the heap. The constructor's n and m are a capacity: set_dimensions() lets the
// following problems use only the leading n' <= n variables and m' <= m rows, at the cost of
// that smaller problem (the RTI passes the slacks and rows in use). The method itself is
// compiled in libsightline (src/dense_qp.cpp); this header keeps the interface and the small
// inline helpers.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string_view>

#include <Eigen/Core>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"  // kInf
#include "sightline/solvers/upper_triangular.hpp"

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
  bool listed_form = true;  // dual steps on V = L^-1 N while it is well conditioned (docs/qp.md,
                            //   "Two forms"); false: always on the orthogonal form J = L^-T Q
  bool report_residuals = true;  // results' objective, primal_residual and dual_residual; false:
                                 //   all three NaN, the solution and multipliers unchanged (saves
                                 //   H z: two triangular products with a given factor). RtiSolver
                                 //   reads none of them and turns it off (RtiSettings::qp)
  bool record_times = true;  // results' solve_time_us and setup_time_us; false: both NaN and the
                             //   clock not read (two readings per solve and per setup).
                             //   RtiSolver times its phases itself and turns it off
                             //   (RtiSettings::qp)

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
  bool orthogonal_form = false;  // the dual steps needed J = L^-T Q (docs/qp.md, "Two forms")
  // The solution's figures (NaN after a solve with DenseQpSettings::report_residuals off).
  double objective = std::numeric_limits<double>::quiet_NaN();     // 1/2 z'Hz + g'z
  double primal_residual = std::numeric_limits<double>::infinity();  // max bound/row violation
  double dual_residual = std::numeric_limits<double>::infinity();    // |H z + g + y_b + C'y_r|_inf
  double solve_time_us = 0.0;  // wall time of the last solve() [us] (NaN: record_times off)
  double setup_time_us = 0.0;  // wall time of the last set_matrices() [us] (NaN: record_times off)
};

class DenseQp;
namespace detail {
/// The real-time iteration's no-copy way into DenseQp, kept out of the QP's interface:
/// set_factored_hessian() without its copies of U and C'. The QP reads both where they lie,
/// here and in every solve until the next set_* call or set_dimensions(), so the storage must
/// stay alive and unchanged until then: RtiSolver's condenser owns it and rewrites U and C only
/// in its next preparation, which borrows them again (a copy of the QP reads the same storage).
/// The same checks and statuses as set_factored_hessian(), and the same solutions to round-off
/// (bitwise where the storage's alignment is that of the QP's own copies); invalid_input also
/// for an outer stride below n.
struct DenseQpBorrow;
}  // namespace detail

class DenseQp {
 public:
  using MatRef = Eigen::Ref<const Eigen::MatrixXd>;
  using VecRef = Eigen::Ref<const Eigen::VectorXd>;
  using IVecRef = Eigen::Ref<const Eigen::VectorXi>;
  /// The row matrix given by its transpose C' (n x m, column-major), for the set_* overloads
  /// below: the storage of a row-major C's transpose() (Condenser builds C by rows), which
  /// they copy as it lies; a column-major C is copied by a strided transposing pass.
  struct ConstraintsTransposed {
    MatRef Ct;
  };
  /// Column-major storage that the caller owns, for detail::DenseQpBorrow. A Map never
  /// copies (an Eigen::Ref may, into a temporary that would dangle); the matrix it views must
  /// itself outlive the borrow, so not a temporary either. The C' of a row-major C (m x n) is
  /// MatView(C.data(), n, m, Eigen::OuterStride<>(C.outerStride())).
  using MatView = Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>>;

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
    dinv_.setZero(n);
    J0_.setZero(n, n);
    J_.setZero(n, n);
    R_.setZero(n, n);
    z_.setZero(n);
    u_.setZero(n);
    d_.setZero(n);
    r_.setZero(n);
    w_.setZero(n);
    v_.setZero(n);
    e_.setZero(n);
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
  QpStatus set_dimensions(int n, int m);

  /// Preparation: stores and factorises H = L L' and C, then refactorises the working set the
  /// next solve will start from. solved on success; not_convex when the Cholesky fails;
  /// invalid_input on wrong dimensions (H n x n, C m x n in the active dimensions), non-finite
  /// entries, a row of C whose squared norm overflows, or asymmetric H. With
  /// HessianTriangle::lower only H's lower triangle is read (and checked), as LAPACK's
  /// uplo = 'L': for a caller that builds H symmetric, it saves the symmetry check's strided
  /// pass over the upper triangle; the results are bitwise the same.
  /// Pass column-major storage (MatrixXd, fixed-size matrices, blocks): anything else makes
  /// Eigen::Ref build a temporary, which allocates (a row-major C goes in as
  /// ConstraintsTransposed{C.transpose()}, which does not).
  QpStatus set_matrices(const MatRef& H, const MatRef& C, HessianTriangle part = HessianTriangle::full) {
    const auto t0 = clock_start();
    return finish_preparation(load_matrices(H, C, false, part), t0);
  }
  /// The same with C given as C' (ConstraintsTransposed).
  QpStatus set_matrices(const MatRef& H, const ConstraintsTransposed& C, HessianTriangle part = HessianTriangle::full) {
    const auto t0 = clock_start();
    return finish_preparation(load_matrices(H, C.Ct, true, part), t0);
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
    const auto t0 = clock_start();
    return finish_preparation(load_factor(U, C, false), t0);
  }
  /// The same with C given as C' (ConstraintsTransposed).
  QpStatus set_factored_hessian(const MatRef& U, const ConstraintsTransposed& C) {
    const auto t0 = clock_start();
    return finish_preparation(load_factor(U, C.Ct, true), t0);
  }

  /// Feedback: solves with the stored matrices (vectors of the active dimensions). Bounds with |value| >= kInf are absent; a
  /// present lb > ub or cl > cu gives primal_infeasible, a NaN anywhere or an infinite g
  /// invalid_input. The outcome is in results().
  QpStatus solve(const VecRef& g, const VecRef& lb, const VecRef& ub, const VecRef& cl,
                 const VecRef& cu) {
    return solve_with(g, false, lb, ub, cl, cu);
  }

  /// Feedback with the gradient in the factor's coordinates, ghat = U^-1 g, after
  /// set_factored_hessian() (invalid_input after set_matrices()): the same problem and results
  /// as solve(U ghat, ...) to round-off. A caller that has ghat directly (an RTI whose
  /// condenser gives ghat = ghat0 + Fhat dx0, Condenser::feedback_vectors_factored) saves the
  /// triangular solve with U that a warm-started solve begins with; g itself is formed (one
  /// product with U) only when the active set changes, or at once when the working set's
  /// factorisation is current at the start (WarmStart::given): there a caller that has g
  /// saves nothing by passing ghat. Non-finite ghat: invalid_input.
  QpStatus solve_factored(const VecRef& ghat, const VecRef& lb, const VecRef& ub, const VecRef& cl,
                          const VecRef& cu) {
    return solve_with(ghat, true, lb, ub, cl, cu);
  }

  /// Switches to WarmStart::given with this set (capacity n + m entries in {-1, 0, +1}, bounds
  /// then rows, as in DenseQpResults::active_set) and factorises it now if the matrices are set.
  /// invalid_input (and nothing changes) on a wrong length or value.
  QpStatus set_warm_start(const IVecRef& active_set);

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
  friend struct detail::DenseQpBorrow;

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
  // C' and the factor as the solves read them: the QP's own copies, or the caller's storage
  // (detail::DenseQpBorrow). Writes go to the own copies, Ct_ and L_.
  [[nodiscard]] MatView Ctm() const {
    return borrowed_ ? MatView(bct_, n_, m_, Eigen::OuterStride<>(bct_stride_))
                     : MatView(Ct_.data(), n_, m_, Eigen::OuterStride<>(Ct_.outerStride()));
  }
  [[nodiscard]] MatView Lm() const {
    return borrowed_ ? MatView(bu_, n_, n_, Eigen::OuterStride<>(bu_stride_))
                     : MatView(L_.data(), n_, n_, Eigen::OuterStride<>(L_.outerStride()));
  }
  auto J0m() { return J0_.topLeftCorner(n_, n_); }
  auto Jm() { return J_.topLeftCorner(n_, n_); }
  auto Jm() const { return J_.topLeftCorner(n_, n_); }

  // The clock of results' times, read only with DenseQpSettings::record_times.
  [[nodiscard]] std::chrono::steady_clock::time_point clock_start() const {
    return settings_.record_times ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
  }
  [[nodiscard]] double elapsed_us(std::chrono::steady_clock::time_point t0) const {
    if (!settings_.record_times) return std::numeric_limits<double>::quiet_NaN();
    return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  }

  // After the matrices are loaded: the working set the next solve starts from.
  QpStatus finish_preparation(QpStatus status, std::chrono::steady_clock::time_point t0);

  // ---- model ----
  // C is C (m x n) or, transposed, C' (n x m) as passed.
  QpStatus load_matrices(const MatRef& H, const MatRef& C, bool transposed, HessianTriangle part);

  // After H_ holds the checked, symmetric H: C (its dimensions checked by the caller), row
  // scales, L.
  QpStatus load_constraints_and_factor(const MatRef& C, bool transposed) {
    if (!load_constraints(C, transposed)) return QpStatus::invalid_input;
    if (!cholesky()) return QpStatus::not_convex;
    return QpStatus::solved;
  }

  // The dimensions of C (or C').
  [[nodiscard]] bool constraints_valid(const MatRef& C, bool transposed) const;
  // C' into Ct_, the row scales; false for a row with a non-finite entry or whose squared
  // norm overflows.
  [[nodiscard]] bool load_constraints(const MatRef& C, bool transposed);

  // set_factored_hessian(): U's upper triangle into L_'s (checked as copied), C, the pivot test.
  QpStatus load_factor(const MatRef& U, const MatRef& C, bool transposed);
  // detail::DenseQpBorrow: the same checks on U and C' where they lie, nothing copied.
  QpStatus borrow_factor(const MatView& U, const MatView& Ct);
  // U's checks (load_factor, borrow_factor): diag(H) into hz_, true when finite (U finite);
  // with kCopy U's upper triangle into L_ in the same pass (defined in dense_qp.cpp).
  template <bool kCopy>
  bool factor_rows_finite(const MatView& U);
  // Then the pivot test on Lm() with diag(H) from hz_, and dinv_ = 1 / diag(U).
  QpStatus factor_pivots();
  // New matrices: nothing derived from the old ones (J0, the listed normals, J and R) is current.
  void matrices_changed() {
    j0_valid_ = false;  // built on demand (ensure_factor): most warm-started solves never need it
    factored_ = false;
    listed_ready_ = false;
  }
  // C' 's row scales (load_constraints, borrow_factor): false for a non-finite row or one
  // whose squared norm overflows.
  [[nodiscard]] bool set_row_scales(const MatView& Ct);

  // J0 = L^-T. X = L^-1 (lower) is built in J_'s storage (every set_matrices path rewrites J_
  // afterwards) one column at a time from the last: with L = [l 0; c L2],
  // X(k+1:, k) = -L2^-1 c / l, and L2^-1 is the trailing block already built (one
  // triangular matrix-vector product per column instead of n triangular solves).
  // With an upper factor U (set_factored_hessian), X = U^-1 (upper) from the first column:
  // with U = [U1 c; 0 u], X(:k, k) = -U1^-1 c / u.
  void invert_factor();

  // Left-looking Cholesky of H_ into the lower triangle of L_ (level-2 only: no blocking buffers).
  bool cholesky();

  // v <- F^-1 v and v <- F^-T v for the factor F of H = F F' (L, or U after set_factored_hessian).
  template <class V>
  void solve_factor(V&& v) {
    if (upper_factor_)
      upper_triangular::solve_in_place(Lm(), dinv_.head(n_), v);
    else
      Lm().template triangularView<Eigen::Lower>().solveInPlace(v);
  }
  template <class V>
  void solve_factor_transposed(V&& v) {
    if (upper_factor_)
      upper_triangular::transposed_solve_in_place(Lm(), dinv_.head(n_), v);
    else
      Lm().transpose().template triangularView<Eigen::Upper>().solveInPlace(v);
  }

  QpStatus solve_with(const VecRef& g, bool factored, const VecRef& lb, const VecRef& ub, const VecRef& cl,
                      const VecRef& cu);
  QpStatus load_vectors(const VecRef& g, bool factored, const VecRef& lb, const VecRef& ub, const VecRef& cl,
                        const VecRef& cu);
  // g_ from ghat = U^-1 g (solve_factored) to g = U ghat, for the steps that need g itself.
  void form_gradient();

  // ---- constraints: k < n is the bound on z_k, k >= n the row k - n. In the GI form every
  // active constraint reads  n_k' z >= b_k  with n_k = -side a_k, b_k = lo (side -1) or -hi (+1).
  [[nodiscard]] double value(int k) const {
    return k < n_ ? z_[k] : Ctm().col(k - n_).dot(z_.head(n_));
  }
  [[nodiscard]] double rhs(int k, int side) const { return side < 0 ? lo_[k] : -hi_[k]; }
  [[nodiscard]] bool is_equality(int k) const { return lo_[k] == hi_[k]; }

  // d = J' n_k: the new normal in the J basis; d1 = d.head(q) lies in the active span.
  void compute_d(int k, int side);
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
  static void givens(double a, double b, double& c, double& s, double& h);
  // (x, y) <- (c x + s y, c y - s x) on columns a and b of J.
  void rotate_j(int a, int b, double c, double s);

  // The working set's list alone: entry q_ becomes constraint k (++q_); entry l is removed and
  // the later ones move up (q_ unchanged: the caller updates its factors, then q_).
  void append_entry(int k, int side, double multiplier, bool equality);
  void erase_entry(int l);

  // Appends constraint k (d_ = J' n_k must be current and independent) to the working set.
  void add_active(int k, int side, double multiplier, bool equality);

  // Removes the working-set entry at position l and restores R to upper triangular.
  void drop_active(int l);

  void clear_active();

  // The working set stays as it is, in the same order, for new matrices; its factorisation is
  // rebuilt only if the solve needs it (ensure_factor, which leaves out constraints that have
  // become dependent).
  void refactor_current() {
    factored_ = false;
    factor_is_given_ = false;
  }

  // J = L^-T Q and R for the listed working set, from scratch, if they are not current.
  void ensure_factor();

  // Removes entry l of a working set that is not factorised (the list only).
  void drop_listed(int l);

  // The warm start's common case without J: the listed set (all inequalities and equalities of
  // the QP in it, independent) held as equalities, through the Cholesky factor alone,
  //   V = L^-1 N, y = L^-1 g, (V'V) u = b + V'y, z = L^-T (V u - y),
  // is already optimal: no multiplier clearly negative, no constraint violated. false leaves the
  // decision to the dual steps (run_listed(), or the J form). Costs O(n^2 q) instead of O(n^3), of which
  // V and the Cholesky factor of V'V do not depend on g: prepare_listed_normals() builds them
  // in set_matrices(), and they stay valid until the list, L or J's storage changes.
  // pd_fresh: whether it left z_, u_ computed for the list as it stands (for run_listed()).
  bool solved_without_factor(bool& pd_fresh);

  // V = L^-1 N for the listed (not factorised) working set, in J's storage (J is not current),
  // and the Cholesky factor of W = V'V in R's (lower). The pivot is the part of v_j outside
  // the span of the earlier ones: the same independence test as try_add. Sets
  // listed_independent_ (false: the listed normals are dependent, the full method decides).
  void prepare_listed_normals();
  // v = L^-1 n_k (n_k = -side a_k) into v (length n): sparse for a bound.
  void listed_normal(int k, int side, Eigen::Ref<Eigen::VectorXd> v);

  // ---- the listed (range-space) form of the dual steps, docs/qp.md "Two forms" ----
  // Steps 2 to 4 of run() on V = L^-1 N and W = chol(V'V) instead of J: O(n^2 + nq) per dual
  // step and no L^-1. true: done, with status; false: the working set (consistent: the list,
  // with its V and W current) is handed to the J form, at the start when the list is not
  // independent and well conditioned, or where a step would add a normal whose part outside
  // the active span is below kListedFreePart of its size (normal equations square the
  // conditioning that J's orthogonal factor keeps).
  // pd_fresh: z_, u_ are already the list's (solved_without_factor() just computed them).
  bool run_listed(QpStatus& status, bool pd_fresh);  // false at once without settings().listed_form
  static constexpr double kListedFreePart = 1e-3;
  [[nodiscard]] bool well_conditioned(double free_sq) const {
    return free_sq >= kListedFreePart * kListedFreePart * d_.head(n_).squaredNorm();
  }
  // d_ = L^-1 n_p given: v_ = W^-1 V'd (the new row of W), r_ = (V'V)^-1 V'd (the dual
  // direction), step_ = d - V r (the part outside the active span, reorthogonalised once);
  // returns |step_|^2.
  double project_on_listed();
  // z and u for the listed set held as equalities: y = L^-1 g, (V'V) u = b + V'y,
  // z = L^-T (V u - y).
  void listed_primal_dual();
  // Appends constraint k (d_, v_ and free_sq from project_on_listed) to the list, V and W.
  void add_listed(int k, int side, double multiplier, bool equality, double free_sq);
  // Removes entry l from the list, V and W (W's rows restored by Givens rotations of columns).
  void drop_listed_normal(int l);

  void factor_given();

  bool try_add(int k, int side);

  // z and u from scratch for the working set held as equalities:
  //   z = J1 R^-T b - J2 J2' g,   u = R^-1 (R^-T b + J1' g).
  void recompute_primal_dual();
  void clamp_multipliers() {
    for (int j = 0; j < q_; ++j)
      if (act_eq_[j] == 0) u_[j] = std::max(u_[j], 0.0);
  }

  // Most violated constraint outside the working set, by distance to its bound; false if none
  // is violated by more than primal_tolerance.
  bool most_violated(int& p, int& side);

  // ---- the dual active-set method ----
  QpStatus run();
  // The working-set entry with the most negative inequality multiplier below -dual_tolerance
  // (-1: none), which step 3 drops.
  [[nodiscard]] int most_negative_multiplier() const;
  // The first active inequality whose multiplier reaches zero along the dual direction r_, and
  // that step length t1 (-1 and infinity: none).
  int first_blocking(double& t1) const;

  void extract_results(QpStatus status);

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
  bool borrowed_ = false;        // Lm(), Ctm() are the caller's U and C' (detail::DenseQpBorrow)
  const double* bu_ = nullptr;   // ... their storage and outer strides
  const double* bct_ = nullptr;
  Eigen::Index bu_stride_ = 0, bct_stride_ = 0;
  bool factored_ = false;        // J and R are those of the listed working set
  bool listed_ready_ = false;    // V and chol(V'V) of the listed set are in J_ and R_
  bool listed_independent_ = false;  // ... and the listed normals passed the independence test
  bool listed_well_conditioned_ = false;  // ... and each pivot is at least kListedFreePart of its column

  // model
  // Storage has the capacity's size; the active problem is its leading part (Hm(), Ctm(), ...).
  Eigen::MatrixXd H_;          // n x n
  Eigen::MatrixXd Ct_;         // C', n x m: rows of C as contiguous columns
  Eigen::VectorXd row_scale_;  // 1 / |C_i|
  Eigen::VectorXd g_;         // g, or ghat = U^-1 g while g_factored_ (solve_factored)
  bool g_factored_ = false;
  Eigen::VectorXd lo_;  // lb then cl, absent sides -inf
  Eigen::VectorXd hi_;  // ub then cu, absent sides +inf

  // workspace
  Eigen::MatrixXd L_;   // factor of H: Cholesky L (lower, H = L L'), or U (upper, H = U U')
  Eigen::VectorXd dinv_;  // set_factored_hessian(): 1 / U(j, j), for the substitutions with U
  Eigen::MatrixXd J0_;  // L^-T (U^-T)
  Eigen::MatrixXd J_;   // L^-T Q; its first q columns span the active normals
  Eigen::MatrixXd R_;   // J1' N = R, upper triangular q x q
  Eigen::VectorXd z_, u_, d_, r_, w_, v_, e_, step_, hz_, cz_;
  Eigen::VectorXi act_idx_, act_side_, act_eq_;  // working set, in factorisation order
  Eigen::VectorXi tmp_idx_, tmp_side_;
  Eigen::VectorXi state_;  // per constraint: side if in the working set, else 0
  Eigen::VectorXi given_;  // the WarmStart::given set
  int q_ = 0;

  DenseQpResults results_;
};

namespace detail {
struct DenseQpBorrow {
  static QpStatus factored_hessian(DenseQp& qp, const DenseQp::MatView& U, const DenseQp::MatView& Ct) {
    const auto t0 = qp.clock_start();
    return qp.finish_preparation(qp.borrow_factor(U, Ct), t0);
  }
};
}  // namespace detail

}  // namespace sightline
