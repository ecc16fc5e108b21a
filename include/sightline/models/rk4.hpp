#pragma once
// Classic fourth-order Runge-Kutta over one shooting interval, with forward sensitivities
// A = dPhi/dx and B = dPhi/du propagated through the stages (exact derivative of the
// discrete map, which is what Gauss-Newton SQP linearises). Small fixed-size products use
// lazyProduct: for 9x9x9 Eigen would otherwise take its dynamic GEMM path (rows + cols + depth
// above EIGEN_GEMM_TO_COEFFBASED_THRESHOLD), several times slower at this size.

#include "sightline/core/error.hpp"

namespace sightline {

struct Rk4Settings {
  int substeps = 1;  ///< RK4 steps per shooting interval [-] (the paper: one per 0.2 s)

  void validate() const {
    if (substeps < 1) throw InvalidArgument("Rk4Settings.substeps", fmt::format("{}", substeps), "must be >= 1");
  }
};

/// x+ = Phi(x, u) for any model with `dynamics(x, u, xdot[, A, B])`. Allocation-free.
template <class Model>
class Rk4 {
 public:
  using State = typename Model::State;
  using Input = typename Model::Input;
  using StateJacobian = typename Model::StateJacobian;
  using InputJacobian = typename Model::InputJacobian;

  explicit Rk4(const Rk4Settings& s = {}) : s_(s) { s_.validate(); }
  [[nodiscard]] const Rk4Settings& settings() const noexcept { return s_; }

  void integrate(const Model& m, const State& x, const Input& u, double dt, State& x_next) const {
    const double h = dt / s_.substeps;
    State xs = x, k1, k2, k3, k4, xt;
    for (int i = 0; i < s_.substeps; ++i) {
      m.dynamics(xs, u, k1);
      xt = xs + 0.5 * h * k1;
      m.dynamics(xt, u, k2);
      xt = xs + 0.5 * h * k2;
      m.dynamics(xt, u, k3);
      xt = xs + h * k3;
      m.dynamics(xt, u, k4);
      xs += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    x_next = xs;
  }

  void integrate(const Model& m, const State& x, const Input& u, double dt, State& x_next, StateJacobian& A,
                 InputJacobian& B) const {
    const double h = dt / s_.substeps;
    State xs = x, k, xt;
    StateJacobian Ak, Kx, Sx, Xs_x;  // stage Jacobian, stage sensitivity, running sums
    InputJacobian Bk, Ku, Su, Xs_u;
    A.setIdentity();
    B.setZero();
    for (int i = 0; i < s_.substeps; ++i) {
      // Stage 1. In the first substep A = I and B = 0 exactly, so Kx = Ak and Ku = Bk (the
      // same numbers the products give, without them).
      m.dynamics(xs, u, k, Ak, Bk);
      if (i == 0) {
        Kx = Ak;
        Ku = Bk;
      } else {
        product(Ak, A, Kx);
        product(Ak, B, Ku);
        Ku += Bk;
      }
      State sum = k;
      Sx = Kx;
      Su = Ku;
      // Stages 2 and 3 at the midpoint, stage 4 at the end.
      const double c[3] = {0.5 * h, 0.5 * h, h};
      const double w[3] = {2.0, 2.0, 1.0};
      for (int j = 0; j < 3; ++j) {
        xt = xs + c[j] * k;
        Xs_x = A + c[j] * Kx;
        Xs_u = B + c[j] * Ku;
        m.dynamics(xt, u, k, Ak, Bk);
        product(Ak, Xs_x, Kx);
        product(Ak, Xs_u, Ku);
        Ku += Bk;
        sum += w[j] * k;
        Sx += w[j] * Kx;
        Su += w[j] * Ku;
      }
      xs += (h / 6.0) * sum;
      A += (h / 6.0) * Sx;
      B += (h / 6.0) * Su;
    }
    x_next = xs;
  }

 private:
  /// out = A X, through the model's structured product when it has one.
  template <class In, class Out>
  static void product(const StateJacobian& A, const In& X, Out& out) {
    if constexpr (requires { Model::jacobian_product(A, X, out); }) {
      Model::jacobian_product(A, X, out);
    } else {
      out.noalias() = A.lazyProduct(X);
    }
  }

  Rk4Settings s_;
};

}  // namespace sightline
