#pragma once
// A user cost term written once as a templated residual functor; its Jacobian comes from
// forward-mode automatic differentiation (Eigen's AutoDiffScalar with a fixed-size derivative
// vector, so nothing allocates). The Ceres AutoDiffCostFunction idea, shaped as a CostTerm.
//
// The functor is `template <class T> void operator()(ctx, [env,] x, u, r) const` with
// x, u, r Eigen vectors of T of the model's sizes and `nr` rows, and `static constexpr int nr`;
// it takes the shared scene (Environment) only if it needs it. Any DynamicsModel M:
// examples/custom_cost.cpp (the quadrotor), examples/custom_problem.cpp (a unicycle).

#include <string>
#include <utility>

#include <Eigen/Core>  // before the unsupported module, which does not include it itself
#include <unsupported/Eigen/AutoDiff>

#include "sightline/costs/cost_term.hpp"
#include "sightline/models/dynamics_model.hpp"

namespace sightline {

/// Where a term contributes.
enum class TermNodes { stages, terminal, all };

template <class Functor, DynamicsModel M>
class AutoDiffCost : public TermBase, public TermTypes<Functor::nr, M::nx, M::nu> {
  using Types = TermTypes<Functor::nr, M::nx, M::nu>;

 public:
  using Model = M;
  using State = typename M::State;
  using Input = typename M::Input;
  using typename Types::JacobianU;
  using typename Types::JacobianX;
  using typename Types::Residual;
  static constexpr int nr = Functor::nr;
  static constexpr int nz = M::nx + M::nu;
  using Derivative = Eigen::Matrix<double, nz, 1>;
  using Dual = Eigen::AutoDiffScalar<Derivative>;

  explicit AutoDiffCost(std::string name, Functor f = {}, TermNodes nodes = TermNodes::stages)
      : TermBase(std::move(name)), f_(std::move(f)), nodes_(nodes) {}

  [[nodiscard]] const Functor& functor() const noexcept { return f_; }
  [[nodiscard]] Functor& functor() noexcept { return f_; }

  [[nodiscard]] bool active_at(const NodeContext& c) const noexcept {
    return nodes_ == TermNodes::all || (c.terminal == (nodes_ == TermNodes::terminal));
  }

  void evaluate(const NodeContext& c, const Environment& env, const State& x, const Input& u, Residual& r,
                JacobianX* Jx, JacobianU* Ju) const {
    if (!Jx && !Ju) {
      call(c, env, x, u, r);
      return;
    }
    Eigen::Matrix<Dual, M::nx, 1> xd;
    Eigen::Matrix<Dual, M::nu, 1> ud;
    for (int i = 0; i < M::nx; ++i) xd[i] = Dual(x[i], nz, i);
    for (int i = 0; i < M::nu; ++i) ud[i] = Dual(u[i], nz, M::nx + i);
    Eigen::Matrix<Dual, nr, 1> rd;
    call(c, env, xd, ud, rd);
    for (int i = 0; i < nr; ++i) {
      r[i] = rd[i].value();
      // A residual that does not depend on (x, u) has an empty derivative vector.
      if (rd[i].derivatives().size() == nz) {
        if (Jx) Jx->row(i) = rd[i].derivatives().template head<M::nx>().transpose();
        if (Ju) Ju->row(i) = rd[i].derivatives().template tail<M::nu>().transpose();
      } else {
        if (Jx) Jx->row(i).setZero();
        if (Ju) Ju->row(i).setZero();
      }
    }
  }

 private:
  template <class X, class U, class R>
  void call(const NodeContext& c, const Environment& env, const X& x, const U& u, R& r) const {
    if constexpr (requires { f_(c, env, x, u, r); }) f_(c, env, x, u, r);
    else f_(c, x, u, r);
  }

  Functor f_;
  TermNodes nodes_;
};

}  // namespace sightline
