#pragma once
// KKT figures and multiplier recovery for the condensed multiple-shooting QP (docs/solver.md):
// the condensed QP's multipliers taken back to the full problem (a multiplier per dynamics
// defect, per path row and per bound), and the objective, defect, constraint violation and
// reduced gradient of a linearisation, from the condenser's data alone (no model evaluation).
// The solvers report them in their summary; SqpSolver::solve() stops on them; the exact
// Hessian and the convexification take the multipliers. Sized once; allocation-free.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "sightline/core/types.hpp"
#include "sightline/solvers/dense_qp.hpp"

namespace sightline {

/// KKT figures of one linearisation.
struct KktFigures {
  double objective = 0.0;             ///< costs plus slack penalties
  double stationarity = 0.0;          ///< |reduced gradient of the Lagrangian|_inf
  double defect = 0.0;                ///< max_k |Phi(x_k, u_k) - x_{k+1}|_inf
  double constraint_violation = 0.0;  ///< worst path row beyond its bounds and slack
};

/// OcpT: the problem (its State, Slacks, RowMultipliers, slack_cost, row_violation); Cond: its
/// Condenser (solvers/condensing.hpp).
template <class OcpT, class Cond>
class KktRecovery {
 public:
  using State = typename OcpT::State;
  using Slacks = typename OcpT::Slacks;
  using RowMultipliers = typename OcpT::RowMultipliers;
  static constexpr int nu = OcpT::nu;
  static constexpr int ns = OcpT::max_slacks;

  KktRecovery() = default;
  /// For a horizon of `horizon` nodes and a condensed QP of up to `num_variables` variables.
  KktRecovery(int horizon, int num_variables)
      : N_(horizon),
        lam_(static_cast<std::size_t>(horizon + 1), State::Zero()),
        yrow_(static_cast<std::size_t>(horizon + 1), RowMultipliers{}),
        yb_(Eigen::VectorXd::Zero(num_variables)),
        resid_(Eigen::VectorXd::Zero(num_variables)) {}

  /// The bound multipliers of the QP just solved, in the full layout: inputs, then every slack
  /// (a slack not in the condensed QP has none).
  void store_bound_multipliers(const Cond& cond, const DenseQpResults& r) {
    const int nU = cond.num_inputs();
    yb_.head(nU) = r.y_bound.head(nU);
    for (int s = 0; s < ns; ++s) {
      const int c = cond.slack_column(s);
      yb_[nU + s] = c >= 0 ? r.y_bound[nU + c] : 0.0;
    }
  }

  /// The QP's multipliers in the full layout from its step (dx over the states, z over the
  /// inputs and slacks): lambda_k of x_k = Phi(x_{k-1}, u_{k-1}) by the backward recursion of
  /// the full QP's stationarity, lambda_k = Q dx + S' du + q + A' lambda_{k+1} + J' y, and the
  /// multipliers of node k's path rows. Returns |lambda|_inf.
  double store_multipliers(const Cond& cond, const DenseQpResults& r, const std::vector<State>& dx,
                           const Eigen::VectorXd& z) {
    // Path rows only (rate rows, node -1, are linear); the two copies of a soft two-sided row
    // add up.
    for (auto& y : yrow_) y.fill(0.0);
    for (int row = 0; row < cond.rows_used(); ++row)
      if (const int k = cond.row_node(row); k >= 0)
        yrow_[static_cast<std::size_t>(k)][static_cast<std::size_t>(cond.row_index(row))] += r.y_row[row];
    State lam = cond.quad[N_].Q.lazyProduct(dx[N_]) + cond.quad[N_].q;
    add_row_multipliers(cond, N_, lam);
    lam_[N_] = lam;
    double m = lam.cwiseAbs().maxCoeff();
    for (int k = N_ - 1; k >= 1; --k) {
      State next = cond.quad[k].Q.lazyProduct(dx[k]) +
                   cond.quad[k].S.transpose().lazyProduct(z.template segment<nu>(nu * k)) + cond.quad[k].q +
                   cond.A[k].transpose().lazyProduct(lam);
      add_row_multipliers(cond, k, next);
      lam = next;
      lam_[k] = lam;
      m = std::max(m, lam.cwiseAbs().maxCoeff());
    }
    return m;
  }

  /// lambda_k of the dynamics defect ending at node k (k = 1..N) from store_multipliers().
  [[nodiscard]] const std::vector<State>& defect_multipliers() const noexcept { return lam_; }
  /// Node k's path-row multipliers from store_multipliers().
  [[nodiscard]] const std::vector<RowMultipliers>& row_multipliers() const noexcept { return yrow_; }
  /// The bound multipliers from store_bound_multipliers(), full layout.
  [[nodiscard]] const Eigen::VectorXd& bound_multipliers() const noexcept { return yb_; }

  /// |reduced gradient of the Lagrangian|_inf at the condensed linearisation, with the last
  /// QP's multipliers: g0 (+ the slack gradient) + C' y_row + y_bound over the inputs and
  /// slacks. The condensed QP holds the slacks in use; a slack not in use now has g0 = 0 and
  /// no row, so only its bound multiplier counts.
  double stationarity(const Cond& cond, const DenseQpResults& r, const Slacks& sl) {
    if (r.y_row.size() != cond.num_rows()) return kInf;
    const int na = cond.num_active_variables(), mu = cond.rows_used();
    auto res = resid_.head(na);
    res = cond.g0.head(na);
    // C' y over the rows with a multiplier (the active ones, a few of the 30 to 40): C is
    // row-major, so each is a contiguous row (the dense product spent most of its work on
    // zero y).
    for (int row = 0; row < mu; ++row)
      if (const double y = r.y_row[row]; y != 0.0) res.noalias() += y * cond.C.row(row).head(na).transpose();
    return stationarity_from_resid(cond, sl);
  }

  /// stationarity() at a linearisation not yet condensed (the inputs of `cond` are new, its
  /// QP the last one's): g0 + C' y by the condenser's adjoint recursion, O(N) instead of a
  /// condensation. The same value to rounding (Condenser.MultiplierGradientEqualsTheCondensedOne).
  double stationarity_before_condensing(Cond& cond, const DenseQpResults& r, const Slacks& sl) {
    if (r.y_row.size() != cond.num_rows()) return kInf;
    cond.multiplier_gradient(r.y_row, resid_);
    return stationarity_from_resid(cond, sl);
  }

  /// KKT figures of the linearisation in `cond` at slacks `sl`, from the condenser's data;
  /// `condensed`: its QP is condensed (else stationarity_before_condensing()).
  void figures(const OcpT& ocp, Cond& cond, const DenseQpResults& r, const Slacks& sl, bool condensed,
               KktFigures& out) {
    out.defect = 0.0;
    for (int k = 0; k < N_; ++k) out.defect = std::max(out.defect, cond.d[k].cwiseAbs().maxCoeff());
    out.objective = ocp.slack_cost(sl);
    for (int k = 0; k <= N_; ++k) out.objective += cond.quad[k].cost;
    out.constraint_violation = 0.0;
    for (int k = 1; k <= N_; ++k) {
      const auto& R = cond.rows[k];
      for (int row = 0; row < R.count; ++row) {
        const double sv = R.slack[row] >= 0 ? sl[R.slack[row]] : 0.0;
        out.constraint_violation =
            std::max({out.constraint_violation, R.lower[row] - sv - R.g[row], R.g[row] - R.upper[row] - sv});
      }
    }
    out.stationarity = condensed ? stationarity(cond, r, sl) : stationarity_before_condensing(cond, r, sl);
  }

 private:
  /// lam += J_k' y_k with node k's row multipliers as store_multipliers() gathered them.
  void add_row_multipliers(const Cond& cond, int k, State& lam) const {
    const auto& R = cond.rows[k];
    const auto& y = yrow_[static_cast<std::size_t>(k)];
    for (int row = 0; row < R.count; ++row) lam += y[static_cast<std::size_t>(row)] * R.J.row(row).transpose();
  }

  /// The rest of stationarity() once resid_ holds g0 + C' y: the bound multipliers and the
  /// slacks' quadratic term.
  double stationarity_from_resid(const Cond& cond, const Slacks& sl) {
    const int nU = cond.num_inputs(), na = cond.num_active_variables();
    auto res = resid_.head(na);
    res.head(nU) += yb_.head(nU);
    double out = 0.0;
    for (int s = 0; s < ns; ++s) {
      const int c = cond.slack_column(s);
      if (c >= 0)
        res[nU + c] += 2.0 * cond.slack_l2[s] * sl[s] + yb_[nU + s];
      else
        out = std::max(out, std::abs(yb_[nU + s]));
    }
    return std::max(out, res.cwiseAbs().maxCoeff());
  }

  int N_ = 0;
  std::vector<State> lam_;
  std::vector<RowMultipliers> yrow_;
  Eigen::VectorXd yb_, resid_;  // full layout (every slack)
};

}  // namespace sightline
