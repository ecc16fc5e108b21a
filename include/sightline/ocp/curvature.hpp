#pragma once
// The second-order parts of the exact Hessian that a term or a model does not give in closed
// form, by forward differences of their analytic first derivatives (Ocp::add_curvature).

#include <algorithm>
#include <cmath>

#include "sightline/core/environment.hpp"
#include "sightline/core/types.hpp"
#include "sightline/costs/cost_term.hpp"

namespace sightline::detail {

/// Forward-difference step for second derivatives from analytic first ones.
inline double fd_step(double v) { return 1.5e-8 * std::max(1.0, std::abs(v)); }

template <int nx, int nu>
Vector<nx + nu> stacked(const Vector<nx>& a, const Vector<nu>& b) {
  Vector<nx + nu> z;
  z << a, b;
  return z;
}

/// H += weight * 2 sum_i r_i d^2 r_i / d(x, u)^2 for cost term t at node c: its closed form
/// when it has add_cost_curvature() (and one there), else forward differences of its analytic
/// Jacobian over the columns where it is nonzero; nothing for a `linear_residual` term.
template <class T, int nx, int nu, class Hessian>
void add_term_curvature(const T& t, const NodeContext& c, const Environment& env, const Vector<nx>& x,
                        const Vector<nu>& u, double weight, Hessian& H) {
  constexpr int nz = nx + nu;
  if constexpr (requires { T::linear_residual; }) {
    if constexpr (T::linear_residual) return;
  }
  if (!t.enabled() || !t.active_at(c)) return;
  if constexpr (has_cost_curvature<T, Vector<nx>, Vector<nu>, Hessian>) {
    // weight |r|^2 has the curvature 2 weight sum_i r_i d^2 r_i (the rest is Gauss-Newton's).
    if (add_cost_curvature(t, c, env, x, u, 2.0 * weight, H)) return;
  }
  typename T::Residual r, rp;
  typename T::JacobianX Jx, Jxp;
  typename T::JacobianU Ju, Jup;
  evaluate_term(t, c, env, x, u, r, &Jx, &Ju);
  if (r.isZero(0.0)) return;
  const Vector<nz> g0 = stacked<nx, nu>(Jx.transpose() * r, Ju.transpose() * r);
  Matrix<nz, nz> D = Matrix<nz, nz>::Zero();
  const int n = c.terminal ? nx : nz;
  for (int j = 0; j < n; ++j) {
    if ((j < nx ? Jx.col(j).isZero(0.0) : Ju.col(j - nx).isZero(0.0))) continue;
    Vector<nx> xp = x;
    Vector<nu> up = u;
    const double h = fd_step(j < nx ? x[j] : u[j - nx]);
    if (j < nx) xp[j] += h;
    else up[j - nx] += h;
    evaluate_term(t, c, env, xp, up, rp, &Jxp, &Jup);
    D.col(j) = (stacked<nx, nu>(Jxp.transpose() * r, Jup.transpose() * r) - g0) / h;
  }
  H += weight * (D + D.transpose());  // 2 weight sym(D)
}

/// H += d^2 (lambda' Phi) / d(x, u)^2 by forward differences of A' lambda and B' lambda, for a
/// model without dynamics_curvature(); `sensitivities(x, u, A, B)` integrates one interval.
template <int nx, int nu, class Sensitivities, class Hessian>
void add_dynamics_curvature_fd(const Vector<nx>& x, const Vector<nu>& u, const Matrix<nx, nx>& A,
                               const Matrix<nx, nu>& B, const Vector<nx>& lambda, Sensitivities&& sensitivities,
                               Hessian& H) {
  constexpr int nz = nx + nu;
  const Vector<nz> g0 = stacked<nx, nu>(A.transpose() * lambda, B.transpose() * lambda);
  Matrix<nz, nz> D;
  Matrix<nx, nx> Ap;
  Matrix<nx, nu> Bp;
  for (int j = 0; j < nz; ++j) {
    Vector<nz> z = stacked<nx, nu>(x, u);
    const double h = fd_step(z[j]);
    z[j] += h;
    sensitivities(z.template head<nx>(), z.template tail<nu>(), Ap, Bp);
    D.col(j) = (stacked<nx, nu>(Ap.transpose() * lambda, Bp.transpose() * lambda) - g0) / h;
  }
  H += 0.5 * (D + D.transpose());
}

/// H_xx += sym of the forward differences of sum_r y_r J_r(x), the path rows' curvature that
/// their terms left to differences; `rows_at(x, rows)` evaluates the node's rows with their
/// Jacobian, `rows` holds them at x.
template <int nx, class Rows, class Multipliers, class RowsAt, class Hessian>
void add_row_curvature_fd(const Vector<nx>& x, const Rows& rows, const Multipliers& y, RowsAt&& rows_at, Hessian& H) {
  const auto weighted = [&](const Rows& R) {
    Vector<nx> g = Vector<nx>::Zero();
    for (int r = 0; r < R.count; ++r) g += y[static_cast<std::size_t>(r)] * R.J.row(r).transpose();
    return g;
  };
  const Vector<nx> g0 = weighted(rows);
  Matrix<nx, nx> D = Matrix<nx, nx>::Zero();
  Rows rp;
  for (int j = 0; j < nx; ++j) {
    if (rows.J.col(j).head(rows.count).isZero(0.0)) continue;
    Vector<nx> xp = x;
    const double h = fd_step(x[j]);
    xp[j] += h;
    rows_at(xp, rp);
    D.col(j) = (weighted(rp) - g0) / h;
  }
  H.template topLeftCorner<nx, nx>() += 0.5 * (D + D.transpose());
}

}  // namespace sightline::detail
