#pragma once
// StagewiseQp: the QP of one SQP or RTI iteration solved without condensing, in O(N) per
// active-set change instead of full condensing's O(N^2) set-up and O(N^2) per change.
//
// The same problem and results as DenseQp on the condensed QP (inputs and slacks as the
// variables z, the states eliminated), and the same method: the dual active-set method of
// Goldfarb and Idnani, here in its range-space form. Every product with the condensed Hessian's
// inverse is one sweep back and one forward of the Riccati recursion that Condenser keeps stage
// by stage (form_stagewise, Condenser::stagewise_solve), so nothing N x N is ever formed:
//  - t = H^-1 n for a constraint's normal n: one sweep (a normal acts on one stage's state or
//    input, or on a slack, whose part of H is diagonal and needs no sweep);
//  - the working set's Schur complement S = N' H^-1 N (q x q, q active constraints) is kept
//    as its Cholesky factor W W' = S, appended to when a constraint joins, updated by Givens
//    rotations when one leaves;
//  - a dual step for the most violated constraint p costs two sweeps, t_p and the primal
//    direction s = H^-1 (n_p - N r), with the dual direction r = S^-1 N' t_p, and O(q^2).
// A warm start from the previous active set costs one sweep per constraint in it (none for a
// slack at its bound) plus two for the primal and dual point; when that set is still optimal,
// as it is on most real-time steps, that is the whole solve. The maths, the conventions and
// the tolerances are in docs/qp.md, "The stage-wise path".
//
// Results follow DenseQpResults exactly (z over the inputs then the slacks in use, the
// multipliers' signs, the active set's layout with rows at capacity n + row), so the solvers'
// multiplier recovery and KKT figures read them unchanged. The range-space form works on the
// normal equations of the active normals (their conditioning squared); a constraint whose
// normal is nearly a combination of the active ones (the part outside their span below
// kFreePart of its size, in the H^-1 metric) counts as dependent, as DenseQp's listed form
// hands such a set to its orthogonal form. Allocation-free after construction.

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"
#include "sightline/solvers/dense_qp.hpp"  // QpStatus, WarmStart, DenseQpSettings, DenseQpResults

namespace sightline {

/// Cond: the problem's Condenser (solvers/condensing.hpp), which holds the QP's data and its
/// stage-wise factorisation.
template <class Cond>
class StagewiseQp {
 public:
  static constexpr int nx = Cond::num_states;
  static constexpr int nu = Cond::num_inputs_per_stage;
  static constexpr int ns = Cond::max_slacks;
  using State = Vector<nx>;
  using Input = Vector<nu>;
  using SlackVec = Eigen::Matrix<double, ns, 1>;
  /// Relative part of a new normal outside the active normals' span (in the H^-1 metric) below
  /// which it counts as dependent: the range-space form squares the conditioning, and a pivot
  /// below kFreePart^2 of its column would leave the Schur factor unreliable.
  static constexpr double kFreePart = 1e-6;

  StagewiseQp() = default;
  /// For the QP of `cond` (its capacity: num_variables() and num_rows()); settings as
  /// DenseQp's (listed_form, report_residuals and record_times do not apply). Allocates
  /// everything; throws InvalidArgument on bad settings.
  StagewiseQp(const Cond& cond, const DenseQpSettings& settings)
      : N_(cond.horizon()), ncap_(cond.num_variables()), mcap_(cond.num_rows()), settings_(settings) {
    settings_.validate();
    const int nc = ncap_ + mcap_;
    qlin_.assign(N_ + 1, State::Zero());
    rlin_.assign(N_, Input::Zero());
    for (auto* x : {&X_, &Xt_, &Xs_, &X0_}) x->assign(N_ + 1, State::Zero());
    for (auto* u : {&U_, &Ut_, &Us_, &U0_}) u->assign(N_, Input::Zero());
    lo_.setZero(nc);
    hi_.setZero(nc);
    state_.setZero(nc);
    act_idx_.setZero(ncap_);
    act_side_.setZero(ncap_);
    act_eq_.setZero(ncap_);
    u_.setZero(ncap_);
    d_.setZero(ncap_);
    r_.setZero(ncap_);
    e_.setZero(ncap_);
    W_.setZero(ncap_, ncap_);
    list_idx_.setZero(ncap_);
    list_side_.setZero(ncap_);
    given_idx_.setZero(ncap_);
    given_side_.setZero(ncap_);
    results_.z.setZero(ncap_);
    results_.y_bound.setZero(ncap_);
    results_.y_row.setZero(mcap_);
    results_.active_set.setZero(nc);
  }

  /// Preparation, after cond.condense() with form_stagewise (or recondense_quadratic()): the
  /// dimensions of this QP and the status of its factorisation: solved, or not_convex where
  /// a stage's pivot block is not positive definite (or a slack's weight is not positive),
  /// invalid_input for non-finite data. The working set of the last solve is kept.
  QpStatus prepare(Cond& cond) {
    cond_ = &cond;
    nU_ = nu * N_;
    n_ = cond.num_active_variables();
    m_ = cond.rows_used();
    hs_.setOnes();
    gs_.setZero();
    for (int s = 0; s < ns; ++s) {
      if (const int c = cond.slack_column(s); c >= 0) {
        hs_[c] = 2.0 * cond.slack_l2[s];
        gs_[c] = cond.slack_l1[s];
        if (!std::isfinite(hs_[c]) || !std::isfinite(gs_[c])) return status_ = QpStatus::invalid_input;
        if (!(hs_[c] > 0.0)) return status_ = QpStatus::not_convex;
      }
    }
    if (!cond.stagewise_ok()) {
      for (int k = 0; k <= N_; ++k) {
        const auto& q = cond.quad[k];
        if (!q.Q.allFinite() || (k < N_ && (!q.R.allFinite() || !q.S.allFinite() || !cond.A[k].allFinite() ||
                                            !cond.B[k].allFinite())))
          return status_ = QpStatus::invalid_input;
      }
      return status_ = QpStatus::not_convex;
    }
    return status_ = QpStatus::solved;
  }

  /// The QP of `cond` (prepared again first if it is not the condenser last prepared: a copied
  /// or moved solver's) for the initial-state step dx0 (the RTI's x0 - x_0; zero in an SQP) with the
  /// inputs' bounds lb <= du <= ub (num_inputs() entries: the bounds minus the current inputs);
  /// the slacks are >= 0 and the rows' bounds are the condenser's (row_lower, row_upper). The
  /// outcome is in results(). invalid_input for non-finite data or no accepted prepare();
  /// primal_infeasible also for some lb > ub.
  template <class VecLb, class VecUb>
  QpStatus solve(Cond& cond, const State& dx0, const VecLb& lb, const VecUb& ub) {
    if (cond_ != &cond) (void)prepare(cond);
    results_.iterations = 0;
    results_.active_set_changes = 0;
    results_.orthogonal_form = false;
    certified_ = false;
    if (status_ != QpStatus::solved || cond_ == nullptr) return finish(status_ == QpStatus::solved ? QpStatus::invalid_input : status_);
    const QpStatus loaded = load_bounds(dx0, lb, ub);
    if (loaded != QpStatus::solved) return finish(loaded);
    dx0_ = dx0;
    const QpStatus st = run();
    certified_ = st == QpStatus::solved && holds_working_set();
    return finish(st);
  }

  /// Forgets the previous and the given working set: the next solve starts cold.
  void reset() noexcept {
    q_ = 0;
    given_ = 0;
    state_.setZero();
  }
  /// Chooses the warm-start mode for the following solves (the given set is kept).
  void set_warm_start(WarmStart mode) noexcept { settings_.warm_start = mode; }
  /// Switches to WarmStart::given with this set (capacity n + m entries in {-1, 0, +1}, bounds
  /// then rows at capacity n + row, as DenseQpResults::active_set). invalid_input (and nothing
  /// changes) on a wrong length or value.
  template <class IVec>
  QpStatus set_warm_start(const IVec& active_set) {
    if (active_set.size() != ncap_ + mcap_) return QpStatus::invalid_input;
    for (Eigen::Index k = 0; k < active_set.size(); ++k)
      if (active_set[k] < -1 || active_set[k] > 1) return QpStatus::invalid_input;
    given_ = 0;
    for (int k = 0; k < ncap_ + mcap_ && given_ < ncap_; ++k) {
      if (active_set[k] == 0) continue;
      given_idx_[given_] = k;  // in the capacity layout; mapped to this QP's in run()
      given_side_[given_++] = active_set[k];
    }
    settings_.warm_start = WarmStart::given;
    return QpStatus::solved;
  }

  [[nodiscard]] const DenseQpResults& results() const noexcept { return results_; }
  [[nodiscard]] const DenseQpSettings& settings() const noexcept { return settings_; }
  [[nodiscard]] int num_variables() const noexcept { return n_; }
  [[nodiscard]] int num_rows() const noexcept { return m_; }
  [[nodiscard]] int working_set_size() const noexcept { return q_; }
  /// The last solve's result is certain: solved, and every constraint of the working set holds
  /// as an equality to kCertifyTolerance (what the normal equations of nearly dependent normals
  /// can break: docs/qp.md). Not for primal_infeasible (a dependence decided numerically is no
  /// proof), max_iterations or a failure: the solvers re-solve those on the condensed path
  /// (RtiSettings::stagewise_fallback).
  [[nodiscard]] bool certified() const noexcept { return certified_; }
  static constexpr double kCertifyTolerance = 1e-6;
  /// Riccati sweeps (stagewise_solve calls) of the last solve.
  [[nodiscard]] int sweeps() const noexcept { return sweeps_; }
  /// The state steps dx_0..dx_N of the last solve's primal point.
  [[nodiscard]] const std::vector<State>& state_steps() const noexcept { return X_; }

 private:
  // ---- constraints: k < nU_ the bound on input entry k, nU_ <= k < n_ on slack column
  //      k - nU_, k >= n_ the row k - n_ of the condenser's layout. In the GI form an active
  //      constraint reads n_k' z >= b_k with n_k = -side a_k, b_k = lo (side -1) or -hi (+1).
  [[nodiscard]] bool is_equality(int k) const { return lo_[k] == hi_[k]; }

  /// a_k' w for the trajectory (X, U, S): the constraint's value at a point (with the free
  /// response in X) or its action on a direction.
  [[nodiscard]] double apply(int k, const std::vector<State>& X, const std::vector<Input>& U,
                             const SlackVec& S) const {
    if (k < nU_) return U[k / nu][k % nu];
    if (k < n_) return S[k - nU_];
    const int row = k - n_;
    const Cond& c = *cond_;
    const int node = c.row_node(row);
    if (node < 0) {
      const int st = c.row_stage(row), i = c.row_index(row);
      return U[st][i] - U[st - 1][i];
    }
    double v = c.rows[node].J.row(c.row_index(row)).dot(X[node]);
    if (const int sc = c.row_slack_column(row); sc >= 0) v += c.row_coefficient(row) * S[sc];
    return v;
  }
  /// n_k' w = -side a_k' w.
  [[nodiscard]] double normal_dot(int k, int side, const std::vector<State>& X, const std::vector<Input>& U,
                                  const SlackVec& S) const {
    return -side * apply(k, X, U, S);
  }

  /// Adds w a_k to the linear terms of the next sweep (qlin_, rlin_, slin_); top_ is the last
  /// stage touched.
  void add_normal(int k, double w) {
    if (k < nU_) {
      rlin_[k / nu][k % nu] += w;
      top_ = std::max(top_, k / nu);
      return;
    }
    if (k < n_) {
      slin_[k - nU_] += w;
      return;
    }
    const int row = k - n_;
    const Cond& c = *cond_;
    const int node = c.row_node(row);
    if (node < 0) {
      const int st = c.row_stage(row), i = c.row_index(row);
      rlin_[st][i] += w;
      rlin_[st - 1][i] -= w;
      top_ = std::max(top_, st);
      return;
    }
    qlin_[node].noalias() += w * c.rows[node].J.row(c.row_index(row)).transpose();
    if (const int sc = c.row_slack_column(row); sc >= 0) slin_[sc] += w * c.row_coefficient(row);
    top_ = std::max(top_, node);
  }
  /// Clears what add_normal(k, .) touched.
  void clear_normal(int k) {
    if (k < nU_) {
      rlin_[k / nu][k % nu] = 0.0;
      return;
    }
    if (k < n_) return;  // slin_ is cleared whole
    const int row = k - n_;
    const Cond& c = *cond_;
    const int node = c.row_node(row);
    if (node < 0) {
      const int st = c.row_stage(row), i = c.row_index(row);
      rlin_[st][i] = 0.0;
      rlin_[st - 1][i] = 0.0;
      return;
    }
    qlin_[node].setZero();
  }

  /// The homogeneous sweep on the linear terms added since top_ = -1 (none: a zero LQ part),
  /// the slacks' part from slin_; clears them afterwards (the normals given).
  void sweep_homogeneous(std::vector<State>& X, std::vector<Input>& U, SlackVec& S, const int* ks, int count) {
    if (top_ >= 0) {
      cond_->stagewise_solve(qlin_, rlin_, top_, false, dx0_, X, U);
      ++sweeps_;
    } else {
      for (auto& x : X) x.setZero();
      for (auto& u : U) u.setZero();
    }
    for (int c = 0; c < ns; ++c) S[c] = -slin_[c] / hs_[c];
    for (int j = 0; j < count; ++j) clear_normal(ks[j]);
    slin_.setZero();
    top_ = -1;
  }

  /// t = H^-1 n_p (n_p = -side a_p): the minimiser with the linear term -n_p = side a_p.
  void hinv_normal(int p, int side, std::vector<State>& X, std::vector<Input>& U, SlackVec& S) {
    top_ = -1;
    add_normal(p, side);
    sweep_homogeneous(X, U, S, &p, 1);
  }

  /// s = H^-1 (n_p - N r) for the working set's first q normals: the linear term
  /// side_p a_p - sum_j r_j side_j a_j.
  void primal_direction(int p, int side, std::vector<State>& X, std::vector<Input>& U, SlackVec& S) {
    top_ = -1;
    add_normal(p, side);
    for (int j = 0; j < q_; ++j) add_normal(act_idx_[j], -r_[j] * act_side_[j]);
    sweep_homogeneous(X, U, S, act_idx_.data(), q_);
    clear_normal(p);
  }

  /// The primal point for multipliers u on the first q of the working set (q = 0: the
  /// unconstrained minimiser): z = H^-1 (N u - g), the linear term g + sum_j u_j side_j a_j,
  /// with the dynamics' defects and dx0.
  void primal_point(int q, std::vector<State>& X, std::vector<Input>& U, SlackVec& S) {
    const Cond& c = *cond_;
    for (int k = 0; k <= N_; ++k) qlin_[k] = c.quad[k].q;
    for (int k = 0; k < N_; ++k) rlin_[k] = c.quad[k].r;
    slin_ = gs_;
    for (int j = 0; j < q; ++j) add_normal(act_idx_[j], u_[j] * act_side_[j]);
    cond_->stagewise_solve(qlin_, rlin_, N_, true, dx0_, X, U);
    ++sweeps_;
    for (int k = 0; k < ns; ++k) S[k] = -slin_[k] / hs_[k];
    for (auto& x : qlin_) x.setZero();
    for (auto& u : rlin_) u.setZero();
    slin_.setZero();
    top_ = -1;
  }

  // ---- the Schur complement's factor W W' = S (lower, q x q)
  /// v <- W^-1 v on the first q entries.
  void solve_w(Eigen::VectorXd& v, int q) const {
    for (int i = 0; i < q; ++i) {
      double t = v[i];
      for (int j = 0; j < i; ++j) t -= W_(i, j) * v[j];
      v[i] = t / W_(i, i);
    }
  }
  /// v <- W^-T v on the first q entries.
  void solve_wt(Eigen::VectorXd& v, int q) const {
    for (int i = q - 1; i >= 0; --i) {
      double t = v[i];
      for (int j = i + 1; j < q; ++j) t -= W_(j, i) * v[j];
      v[i] = t / W_(i, i);
    }
  }

  /// Appends constraint k (side, multiplier) with d = N' H^-1 n_k (d_ on the first q_) and the
  /// squared pivot pi (> 0) to the set and to W.
  void append(int k, int side, double multiplier, bool equality, double pi) {
    solve_w(d_, q_);  // the new row of W: W^-1 d
    for (int j = 0; j < q_; ++j) W_(q_, j) = d_[j];
    W_(q_, q_) = std::sqrt(pi);
    act_idx_[q_] = k;
    act_side_[q_] = side;
    act_eq_[q_] = equality ? 1 : 0;
    u_[q_] = multiplier;
    state_[k] = side;
    ++q_;
  }

  /// Removes entry l from the set and from W (Givens rotations of columns restore the lower
  /// triangle: S without row and column l is (W without row l)(W without row l)').
  void drop(int l) {
    state_[act_idx_[l]] = 0;
    const int q = q_;
    for (int i = l; i + 1 < q; ++i) {
      for (int j = 0; j <= i + 1; ++j) W_(i, j) = W_(i + 1, j);
      act_idx_[i] = act_idx_[i + 1];
      act_side_[i] = act_side_[i + 1];
      act_eq_[i] = act_eq_[i + 1];
      u_[i] = u_[i + 1];
    }
    for (int j = l; j + 1 < q; ++j) {
      const double a = W_(j, j), b = W_(j, j + 1);
      if (b == 0.0) {
        if (a < 0.0)
          for (int i = j; i + 1 < q; ++i) W_(i, j) = -W_(i, j);
        continue;
      }
      const double h = std::hypot(a, b), c = a / h, s = b / h;
      for (int i = j; i + 1 < q; ++i) {
        const double x = W_(i, j), y = W_(i, j + 1);
        W_(i, j) = c * x + s * y;
        W_(i, j + 1) = c * y - s * x;
      }
      W_(j, j + 1) = 0.0;
    }
    for (int j = 0; j < q; ++j) W_(q - 1, j) = 0.0;
    for (int i = 0; i + 1 < q; ++i) W_(i, q - 1) = 0.0;
    --q_;
  }

  /// Tries to add constraint k (side) to the factor for the warm start: one sweep for t, its
  /// products with the set, the pivot by the Schur complement (the accurate primal direction is
  /// not needed here: a doubtful pivot leaves k out, and the dual steps take it back if it is
  /// needed). Multiplier 0 (recompute_multipliers() sets them).
  bool warm_add(int k, int side) {
    if (q_ >= n_) return false;  // n independent normals at most
    hinv_normal(k, side, Xt_, Ut_, St_);
    for (int j = 0; j < q_; ++j) d_[j] = normal_dot(act_idx_[j], act_side_[j], Xt_, Ut_, St_);
    const double pt = normal_dot(k, side, Xt_, Ut_, St_);
    e_.head(q_) = d_.head(q_);
    solve_w(e_, q_);
    const double pi = pt - e_.head(q_).squaredNorm();
    if (!(pt > 0.0) || !(pi > kFreePart * kFreePart * pt)) return false;
    append(k, side, 0.0, is_equality(k), pi);
    return true;
  }

  /// The multipliers of the set held as equalities, u = S^-1 (b - N' z0) with the
  /// unconstrained minimiser z0 (X0_, U0_, S0_), from the factor alone (no sweep).
  void multipliers_from_factor() {
    for (int j = 0; j < q_; ++j) {
      const int k = act_idx_[j];
      const double v = apply(k, X0_, U0_, S0_);
      e_[j] = act_side_[j] < 0 ? lo_[k] - v : v - hi_[k];
    }
    solve_w(e_, q_);
    solve_wt(e_, q_);
    u_.head(q_) = e_.head(q_);
  }
  /// multipliers_from_factor(), then the primal point z = z0 + H^-1 N u (one sweep).
  void recompute_primal_dual() {
    multipliers_from_factor();
    primal_point(q_, X_, U_, S_);
  }
  [[nodiscard]] int most_negative_multiplier() const {
    int worst = -1;
    double best = -settings_.dual_tolerance;
    for (int j = 0; j < q_; ++j)
      if (act_eq_[j] == 0 && u_[j] < best) {
        best = u_[j];
        worst = j;
      }
    return worst;
  }
  void clamp_multipliers() {
    for (int j = 0; j < q_; ++j)
      if (act_eq_[j] == 0) u_[j] = std::max(u_[j], 0.0);
  }

  /// The most violated constraint outside the set, by its violation over the size of its
  /// normal; false if none is violated by more than primal_tolerance.
  bool most_violated(int& p, int& side) const {
    const double tol = settings_.primal_tolerance;
    double best = 0.0;
    p = -1;
    const int nc = n_ + m_;
    for (int k = 0; k < nc; ++k) {
      if (state_[k] != 0) continue;
      if (lo_[k] == -kInf && hi_[k] == kInf) continue;
      const double v = apply(k, X_, U_, S_);
      const double below = lo_[k] - v, above = v - hi_[k];
      const double scale = k < n_ ? 1.0 : row_scale(k - n_);
      if (below > tol && below * scale > best) {
        best = below * scale;
        p = k;
        side = -1;
      } else if (above > tol && above * scale > best) {
        best = above * scale;
        p = k;
        side = 1;
      }
    }
    return p >= 0;
  }
  /// Every working-set constraint holds at the primal point as an equality, to
  /// kCertifyTolerance over the size of its normal.
  [[nodiscard]] bool holds_working_set() const {
    for (int j = 0; j < q_; ++j) {
      const int k = act_idx_[j];
      const double v = apply(k, X_, U_, S_);
      const double gap = act_side_[j] < 0 ? v - lo_[k] : hi_[k] - v;
      const double scale = k < n_ ? 1.0 : row_scale(k - n_);
      if (!(std::abs(gap) * scale <= kCertifyTolerance)) return false;
    }
    return true;
  }

  /// 1 / |a| of a row in the stage-wise variables.
  [[nodiscard]] double row_scale(int row) const {
    const Cond& c = *cond_;
    const int node = c.row_node(row);
    if (node < 0) return 0.7071067811865476;
    const double n2 = c.rows[node].J.row(c.row_index(row)).squaredNorm() + c.row_coefficient(row) * c.row_coefficient(row);
    return n2 > 0.0 ? 1.0 / std::sqrt(n2) : 1.0;
  }

  /// The first active inequality whose multiplier reaches zero along -r, and that step t1.
  int first_blocking(double& t1) const {
    int block = -1;
    t1 = kInf;
    for (int j = 0; j < q_; ++j) {
      if (act_eq_[j] != 0 || !(r_[j] > 0.0)) continue;
      const double t = u_[j] / r_[j];
      if (t < t1) {
        t1 = t;
        block = j;
      }
    }
    return block;
  }

  template <class VecLb, class VecUb>
  QpStatus load_bounds(const State& dx0, const VecLb& lb, const VecUb& ub) {
    if (!dx0.allFinite()) return QpStatus::invalid_input;
    bool crossed = false;
    const auto set = [&](int k, double lo, double hi) -> bool {
      if (std::isnan(lo) || std::isnan(hi)) return false;
      lo_[k] = lo <= -kInf ? -kInf : lo;
      hi_[k] = hi >= kInf ? kInf : hi;
      crossed = crossed || lo_[k] > hi_[k];
      return true;
    };
    for (int k = 0; k < nU_; ++k)
      if (!set(k, lb[k], ub[k])) return QpStatus::invalid_input;
    for (int k = nU_; k < n_; ++k) set(k, 0.0, kInf);
    const Cond& c = *cond_;
    for (int row = 0; row < m_; ++row) {
      if (!set(n_ + row, c.row_lower(row), c.row_upper(row))) return QpStatus::invalid_input;
      if (const int node = c.row_node(row); node >= 0 && !c.rows[node].J.row(c.row_index(row)).allFinite())
        return QpStatus::invalid_input;
    }
    for (int k = 0; k <= N_; ++k)
      if (!c.quad[k].q.allFinite() || (k < N_ && (!c.quad[k].r.allFinite() || !c.d[k].allFinite())))
        return QpStatus::invalid_input;
    return crossed ? QpStatus::primal_infeasible : QpStatus::solved;
  }

  QpStatus run() {
    int& iterations = results_.iterations;
    int& changes = results_.active_set_changes;
    sweeps_ = 0;
    const int max_iterations = settings_.max_iterations > 0 ? settings_.max_iterations : 10 * (n_ + m_) + 10;
    // 1. The working set to start from: the last solve's (WarmStart::previous) with the sides
    //    that are still present, factorised anew (the matrices are new); then the equalities.
    int kept = 0;
    if (settings_.warm_start == WarmStart::previous) {
      for (int j = 0; j < q_; ++j) {  // in the last QP's layout: its n_ was prev_n_
        const int k = act_idx_[j];
        const int mapped = k < prev_n_ ? (k < n_ ? k : -1) : (k - prev_n_ < m_ ? n_ + (k - prev_n_) : -1);
        if (mapped < 0) continue;
        list_idx_[kept] = mapped;
        list_side_[kept++] = act_side_[j];
      }
    } else if (settings_.warm_start == WarmStart::given) {
      for (int j = 0; j < given_; ++j) {
        const int k = given_idx_[j];  // bounds j < n_ of this QP, rows at ncap_ + row
        const int mapped = k < ncap_ ? (k < n_ ? k : -1) : (k - ncap_ < m_ ? n_ + (k - ncap_) : -1);
        if (mapped < 0) continue;
        list_idx_[kept] = mapped;
        list_side_[kept++] = given_side_[j];
      }
    }
    q_ = 0;
    prev_n_ = n_;
    state_.setZero();
    for (int j = 0; j < kept; ++j) {
      const int k = list_idx_[j], side = list_side_[j];
      if (k >= n_ + m_ || state_[k] != 0 || !std::isfinite(side < 0 ? lo_[k] : hi_[k]) || !warm_add(k, side))
        ++changes;
    }
    for (int k = 0; k < n_ + m_; ++k)
      if (state_[k] == 0 && is_equality(k) && std::isfinite(lo_[k]) && warm_add(k, -1)) ++changes;
    // 2. The unconstrained minimiser, then the set's point; while an inequality's multiplier is
    //    clearly negative, drop the worst (no sweep: u comes from the factor, z at the end).
    primal_point(0, X0_, U0_, S0_);
    for (;;) {
      multipliers_from_factor();
      const int worst = most_negative_multiplier();
      if (worst < 0) break;
      drop(worst);
      ++changes;
      ++iterations;
    }
    clamp_multipliers();
    if (q_ > 0) {
      primal_point(q_, X_, U_, S_);
    } else {
      X_ = X0_;
      U_ = U0_;
      S_ = S0_;
    }
    // 3. Dual steps: add the most violated constraint p, dropping blocking ones on the way.
    bool fresh = true;
    for (;;) {
      int p = -1, side = 0;
      if (!most_violated(p, side)) {
        if (fresh) return QpStatus::solved;
        recompute_primal_dual();  // steps update z and u incrementally: confirm from the factor
        clamp_multipliers();
        fresh = true;
        continue;
      }
      fresh = false;
      double up = 0.0;
      for (;;) {
        if (iterations >= max_iterations) return QpStatus::max_iterations;
        ++iterations;
        hinv_normal(p, side, Xt_, Ut_, St_);
        for (int j = 0; j < q_; ++j) d_[j] = normal_dot(act_idx_[j], act_side_[j], Xt_, Ut_, St_);
        const double pt = normal_dot(p, side, Xt_, Ut_, St_);
        r_.head(q_) = d_.head(q_);
        solve_w(r_, q_);
        solve_wt(r_, q_);
        double t1 = 0.0;
        const int block = first_blocking(t1);
        primal_direction(p, side, Xs_, Us_, Ss_);
        const double pi = normal_dot(p, side, Xs_, Us_, Ss_);
        if (q_ >= n_ || !(pt > 0.0) || !(pi > kFreePart * kFreePart * pt)) {
          // No primal direction: n_p is (nearly) a combination of active normals.
          if (block < 0) return QpStatus::primal_infeasible;
          u_.head(q_) -= t1 * r_.head(q_);
          up += t1;
          drop(block);
          ++changes;
          continue;
        }
        const double v = apply(p, X_, U_, S_);
        const double gap = side < 0 ? v - lo_[p] : hi_[p] - v;  // < 0 while violated
        const double t2 = -gap / pi > 0.0 ? -gap / pi : 0.0;  // (NaN: 0, then refused below)
        if (!std::isfinite(gap) || !std::isfinite(t2)) return QpStatus::invalid_input;
        const bool full = block < 0 || t2 <= t1;  // with nothing to block, p joins
        const double t = full ? t2 : t1;
        for (int k = 0; k <= N_; ++k) X_[k] += t * Xs_[k];
        for (int k = 0; k < N_; ++k) U_[k] += t * Us_[k];
        S_ += t * Ss_;
        if (q_ > 0) u_.head(q_) -= t * r_.head(q_);
        up += t;
        if (full) {
          append(p, side, up, is_equality(p), pi);  // d_ still holds N' t_p
          ++changes;
          break;
        }
        drop(block);
        ++changes;
      }
    }
  }

  QpStatus finish(QpStatus status) {
    DenseQpResults& res = results_;
    res.status = status;
    res.z.setZero();
    res.y_bound.setZero();
    res.y_row.setZero();
    res.active_set.setZero();
    res.objective = std::numeric_limits<double>::quiet_NaN();
    res.primal_residual = std::numeric_limits<double>::quiet_NaN();
    res.dual_residual = std::numeric_limits<double>::quiet_NaN();
    res.solve_time_us = std::numeric_limits<double>::quiet_NaN();
    res.setup_time_us = std::numeric_limits<double>::quiet_NaN();
    if (cond_ == nullptr || (status != QpStatus::solved && status != QpStatus::max_iterations &&
                             status != QpStatus::primal_infeasible))
      return status;
    for (int k = 0; k < N_; ++k) res.z.template segment<nu>(nu * k) = U_[k];
    for (int c = 0; c < n_ - nU_; ++c) res.z[nU_ + c] = S_[c];
    for (int j = 0; j < q_; ++j) {
      const int k = act_idx_[j];
      const double y = act_side_[j] * u_[j];
      if (k < n_)
        res.y_bound[k] = y;
      else
        res.y_row[k - n_] = y;
      res.active_set[k < n_ ? k : ncap_ + (k - n_)] = act_eq_[j] != 0 ? (y > 0.0 ? 1 : -1) : act_side_[j];
    }
    return status;
  }

  int N_ = 0, ncap_ = 0, mcap_ = 0;
  int nU_ = 0, n_ = 0, m_ = 0;  // this QP's dimensions (prepare)
  DenseQpSettings settings_;
  Cond* cond_ = nullptr;
  QpStatus status_ = QpStatus::invalid_input;  // of the last prepare()
  State dx0_ = State::Zero();
  SlackVec hs_ = SlackVec::Ones(), gs_ = SlackVec::Zero();  // the slack columns' H and g
  // Linear terms of the next sweep (zero between sweeps) and the last stage they touch.
  std::vector<State> qlin_;
  std::vector<Input> rlin_;
  SlackVec slin_ = SlackVec::Zero();
  int top_ = -1;
  // Trajectories: the primal point, t = H^-1 n_p, the primal direction, the unconstrained
  // minimiser.
  std::vector<State> X_, Xt_, Xs_, X0_;
  std::vector<Input> U_, Ut_, Us_, U0_;
  SlackVec S_ = SlackVec::Zero(), St_ = SlackVec::Zero(), Ss_ = SlackVec::Zero(), S0_ = SlackVec::Zero();
  Eigen::VectorXd lo_, hi_;
  Eigen::VectorXi state_;  // per constraint: its side while in the working set, else 0
  Eigen::VectorXi act_idx_, act_side_, act_eq_;
  Eigen::VectorXd u_, d_, r_, e_;
  Eigen::MatrixXd W_;
  Eigen::VectorXi list_idx_, list_side_;  // the warm start's list
  Eigen::VectorXi given_idx_, given_side_;  // WarmStart::given's set (capacity layout)
  int q_ = 0, sweeps_ = 0, given_ = 0;
  int prev_n_ = 0;  // n_ of the QP the working set belongs to
  bool certified_ = false;
  DenseQpResults results_;
};

}  // namespace sightline
