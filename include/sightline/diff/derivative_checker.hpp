#pragma once
// Derivative checking as library code: compare any analytic Jacobian with central finite
// differences and report the worst entry. Used by the tests on every model, integrator, cost
// term and constraint, and available to users for their own terms.

#include <cmath>
#include <limits>
#include <string>

#include <fmt/format.h>

#include "sightline/core/environment.hpp"
#include "sightline/costs/cost_term.hpp"
#include "sightline/models/rk4.hpp"

namespace sightline {

struct DerivativeCheckSettings {
  /// Relative step: h_j = step * max(1, |z_j|). eps^(1/3) balances truncation and round-off.
  double step = std::cbrt(std::numeric_limits<double>::epsilon());
  /// Largest accepted error |J_analytic - J_fd| / max(1, |J_fd|) [-].
  double tolerance = 1e-6;
};

/// The worst entry of one comparison.
struct DerivativeReport {
  double max_error = 0.0;  ///< |a - f| / max(1, |f|) at the worst entry
  int row = -1;            ///< its row (-1 when the Jacobian is empty)
  int col = -1;            ///< its column
  double analytic = 0.0;   ///< analytic value there
  double numeric = 0.0;    ///< finite-difference value there
  bool finite = true;      ///< every analytic and numeric entry finite

  [[nodiscard]] bool ok(double tolerance) const { return finite && max_error <= tolerance; }
  [[nodiscard]] std::string to_string() const {
    return fmt::format("max error {:.3e} at ({}, {}): analytic {:.12g}, finite difference {:.12g}{}", max_error, row,
                       col, analytic, numeric, finite ? "" : " (non-finite entries)");
  }
  /// Keeps the worse of two reports (for checking several Jacobians at once).
  void merge(const DerivativeReport& o, int col_offset = 0) {
    finite = finite && o.finite;
    if (o.max_error > max_error) {
      *this = DerivativeReport{o.max_error, o.row, o.col + col_offset, o.analytic, o.numeric, finite};
    }
  }
};

/// Compares J (M x N) with central differences of f: R^N -> R^M, f(z, out).
template <int M, int N, class F>
DerivativeReport compare_jacobian(F&& f, const Vector<N>& z, const Matrix<M, N>& J,
                                  const DerivativeCheckSettings& s = {}) {
  DerivativeReport rep;
  Vector<N> zp = z, zm = z;
  Vector<M> fp, fm;
  for (int j = 0; j < N; ++j) {
    const double h = s.step * std::max(1.0, std::abs(z[j]));
    zp[j] = z[j] + h;
    zm[j] = z[j] - h;
    f(zp, fp);
    f(zm, fm);
    zp[j] = zm[j] = z[j];
    for (int i = 0; i < M; ++i) {
      const double fd = (fp[i] - fm[i]) / (2.0 * h);
      const double a = J(i, j);
      if (!std::isfinite(fd) || !std::isfinite(a)) {
        rep.finite = false;
        continue;
      }
      const double err = std::abs(a - fd) / std::max(1.0, std::abs(fd));
      if (err > rep.max_error || rep.row < 0) rep = DerivativeReport{err, i, j, a, fd, rep.finite};
    }
  }
  return rep;
}

/// Checks a map f(x, u) -> R^nx whose Jacobians are written by `with_jacobians(x, u, f, A, B)`
/// and whose value alone by `value(x, u, f)`; columns numbered x first, then u.
template <class Model, class WithJacobians, class Value>
DerivativeReport check_state_map(const typename Model::State& x, const typename Model::Input& u,
                                 WithJacobians&& with_jacobians, Value&& value, const DerivativeCheckSettings& s) {
  constexpr int nx = Model::nx, nu = Model::nu;
  typename Model::State fx;
  typename Model::StateJacobian A;
  typename Model::InputJacobian B;
  with_jacobians(x, u, fx, A, B);
  Vector<nx + nu> z;
  z << x, u;
  Matrix<nx, nx + nu> J;
  J << A, B;
  return compare_jacobian<nx, nx + nu>(
      [&](const Vector<nx + nu>& zz, Vector<nx>& out) {
        typename Model::State f;
        value(typename Model::State(zz.template head<nx>()), typename Model::Input(zz.template tail<nu>()), f);
        out = f;
      },
      z, J, s);
}

/// df/dx and df/du of a continuous-time model.
template <class Model>
DerivativeReport check_model(const Model& m, const typename Model::State& x, const typename Model::Input& u,
                             const DerivativeCheckSettings& s = {}) {
  return check_state_map<Model>(
      x, u, [&](const auto& xx, const auto& uu, auto& f, auto& A, auto& B) { m.dynamics(xx, uu, f, A, B); },
      [&](const auto& xx, const auto& uu, auto& f) { m.dynamics(xx, uu, f); }, s);
}

/// dPhi/dx and dPhi/du of one RK4 shooting interval.
template <class Model>
DerivativeReport check_integrator(const Model& m, const Rk4<Model>& rk, const typename Model::State& x,
                                  const typename Model::Input& u, double dt, const DerivativeCheckSettings& s = {}) {
  return check_state_map<Model>(
      x, u, [&](const auto& xx, const auto& uu, auto& f, auto& A, auto& B) { rk.integrate(m, xx, uu, dt, f, A, B); },
      [&](const auto& xx, const auto& uu, auto& f) { rk.integrate(m, xx, uu, dt, f); }, s);
}

/// dr/dx and dr/du of a cost term at one node.
template <class Term>
DerivativeReport check_term(const Term& term, const NodeContext& c, const Environment& env,
                            const typename Term::State& x, const typename Term::Input& u,
                            const DerivativeCheckSettings& s = {}) {
  constexpr int nx = Term::State::RowsAtCompileTime, nu = Term::Input::RowsAtCompileTime, nr = Term::nr;
  typename Term::Residual r;
  typename Term::JacobianX Jx;
  typename Term::JacobianU Ju;
  detail::evaluate_term(term, c, env, x, u, r, &Jx, &Ju);
  Vector<nx + nu> z;
  z << x, u;
  Matrix<nr, nx + nu> J;
  J << Jx, Ju;
  return compare_jacobian<nr, nx + nu>(
      [&](const Vector<nx + nu>& zz, Vector<nr>& out) {
        typename Term::Residual rr;
        const typename Term::State xs = zz.template head<nx>();
        const typename Term::Input us = zz.template tail<nu>();
        detail::evaluate_term(term, c, env, xs, us, rr, static_cast<typename Term::JacobianX*>(nullptr),
                              static_cast<typename Term::JacobianU*>(nullptr));
        out = rr;
      },
      z, J, s);
}

}  // namespace sightline
