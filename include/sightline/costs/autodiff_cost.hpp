#pragma once
// A user cost term written once as a templated residual functor; its Jacobian comes from
// forward-mode automatic differentiation (Eigen's AutoDiffScalar with a fixed-size derivative
// vector, so nothing allocates). The Ceres AutoDiffCostFunction idea, shaped as a CostTerm.
//
//   struct Altitude {
//     static constexpr int nr = 1;
//     template <class T>
//     void operator()(const NodeContext&, const Environment&, const Eigen::Matrix<T, 9, 1>& x,
//                     const Eigen::Matrix<T, 4, 1>& u, Eigen::Matrix<T, 1, 1>& r) const;
//   };
//   AutoDiffCost<Altitude> term("altitude", Altitude{});
//
// See examples/custom_cost.cpp.

#include <string>
#include <utility>

#include <Eigen/Core>  // before the unsupported module, which does not include it itself
#include <unsupported/Eigen/AutoDiff>

#include "sightline/costs/cost_term.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

/// Where a term contributes.
enum class TermNodes { stages, terminal, all };

template <class Functor, class M = QuadrotorModel>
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
      f_(c, env, x, u, r);
      return;
    }
    Eigen::Matrix<Dual, M::nx, 1> xd;
    Eigen::Matrix<Dual, M::nu, 1> ud;
    for (int i = 0; i < M::nx; ++i) xd[i] = Dual(x[i], nz, i);
    for (int i = 0; i < M::nu; ++i) ud[i] = Dual(u[i], nz, M::nx + i);
    Eigen::Matrix<Dual, nr, 1> rd;
    f_(c, env, xd, ud, rd);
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
  Functor f_;
  TermNodes nodes_;
};

}  // namespace sightline
