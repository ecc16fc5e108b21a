#pragma once
// The Gauss-Newton model of a cost term's |r|^2 from its residual and Jacobians, the kernel
// Ocp::node_quadratic() runs for every term without an add_gauss_newton() of its own.

#include "sightline/core/types.hpp"
#include "sightline/costs/cost_term.hpp"

namespace sightline::detail {

/// out += the Gauss-Newton model of |r|^2: cost |r|^2, 2 J'J, 2 J'r. Flattened (only these
/// products, not the term's evaluate(), which would make every instantiation several times
/// larger), and shared by the terms of one residual size.
template <int nr, int nx, int nu>
SIGHTLINE_FLATTEN void add_gauss_newton(const Vector<nr>& r, const Matrix<nr, nx>& Jx, const Matrix<nr, nu>& Ju,
                                        bool terminal, NodeQuadratic<nx, nu>& out) {
  out.cost += r.squaredNorm();
  // 2 J'J and 2 J'r on the part of J that is not structurally zero: terms fill fixed-capacity
  // rows (the avoidance term one per obstacle slot), and most depend on x or u only. Exact
  // zeros add nothing, so skipping them changes no result.
  int rows = nr;
  while (rows > 0 && r[rows - 1] == 0.0 && Jx.row(rows - 1).isZero(0.0) && Ju.row(rows - 1).isZero(0.0)) --rows;
  if (rows == 0) return;
  int x0 = 0;
  int x1 = nx;
  while (x0 < nx && Jx.col(x0).head(rows).isZero(0.0)) ++x0;
  while (x1 > x0 && Jx.col(x1 - 1).head(rows).isZero(0.0)) --x1;
  const bool has_u = !terminal && !Ju.topRows(rows).isZero(0.0);
  if (rows == nr) {  // all rows: fixed-size products (faster than dynamic blocks)
    if constexpr (nr == nx) {
      // A diagonal Jx (a state-tracking term with diagonal weights): 2 Jx'Jx is diagonal too.
      // Off-diagonal part zero: its sum of magnitudes (vectorised) is 0, and NaN or inf
      // if any entry is non-finite, which then takes the dense path as before.
      bool diagonal = x0 == 0 && x1 == nx;
      if (diagonal) {
        Matrix<nr, nx> off = Jx;
        off.diagonal().setZero();
        diagonal = off.cwiseAbs().sum() == 0.0;
      }
      if (diagonal) {
        const Vector<nx> dx = Jx.diagonal();
        out.Q.diagonal() += 2.0 * dx.cwiseAbs2();
        out.q += 2.0 * dx.cwiseProduct(r);
        if (has_u) out.S.noalias() += 2.0 * Ju.transpose() * dx.asDiagonal();
        x1 = x0;  // done
      }
    }
    if (x0 == 0 && x1 == nx) {
      out.Q.noalias() += 2.0 * Jx.transpose().lazyProduct(Jx);
      out.q.noalias() += 2.0 * Jx.transpose() * r;
      if (has_u) out.S.noalias() += 2.0 * Ju.transpose().lazyProduct(Jx);
      x1 = x0;  // done
    }
    if (has_u) {
      out.R.noalias() += 2.0 * Ju.transpose().lazyProduct(Ju);
      out.r.noalias() += 2.0 * Ju.transpose() * r;
    }
  } else if (has_u) {
    const auto ju = Ju.topRows(rows);
    out.R.noalias() += 2.0 * ju.transpose().lazyProduct(ju);
    out.r.noalias() += 2.0 * ju.transpose().lazyProduct(r.head(rows));
  }
  if (x1 > x0) {
    const auto jx = Jx.block(0, x0, rows, x1 - x0);
    out.Q.block(x0, x0, x1 - x0, x1 - x0).noalias() += 2.0 * jx.transpose().lazyProduct(jx);
    out.q.segment(x0, x1 - x0).noalias() += 2.0 * jx.transpose().lazyProduct(r.head(rows));
    if (has_u) out.S.middleCols(x0, x1 - x0).noalias() += 2.0 * Ju.topRows(rows).transpose().lazyProduct(jx);
  }
}

}  // namespace sightline::detail
