#pragma once
// Action objective c_a = (u - u_ref)' R (u - u_ref) at every stage node; u_ref defaults to hover.

#include "sightline/costs/cost_term.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

class ActionCost : public TermBase, public TermTypes<4, 9, 4> {
 public:
  using Model = QuadrotorModel;
  using State = Model::State;
  using Input = Model::Input;
  /// r is affine in (x, u): no curvature beyond Gauss-Newton (Ocp::add_curvature skips it).
  static constexpr bool linear_residual = true;
  using Weight = Matrix<4, 4>;

  /// Defaults: the reference's, thrust unpenalised, 100 on roll, pitch and yaw-rate commands.
  static Weight default_R() { return Vector<4>(0.0, 100.0, 100.0, 100.0).asDiagonal(); }

  explicit ActionCost(const Weight& R = default_R(), const Input& u_ref = QuadrotorModel().hover_input())
      : TermBase("action") {
    set_weight(R);
    set_reference(u_ref);
  }

  void set_weight(const Weight& R) {
    S_ = weight_sqrt<4>("ActionCost.R", R);
    R_ = R;
    G_ = 2.0 * S_.transpose() * S_;
  }
  [[nodiscard]] const Weight& R() const noexcept { return R_; }
  void set_reference(const Input& u_ref) {
    check::finite("ActionCost.u_ref", u_ref);
    u_ref_ = u_ref;
  }
  [[nodiscard]] const Input& reference() const noexcept { return u_ref_; }

  [[nodiscard]] bool active_at(const NodeContext& c) const noexcept { return !c.terminal; }

  void evaluate(const NodeContext&, const Environment&, const State&, const Input& u, Residual& r, JacobianX* Jx,
                JacobianU* Ju) const {
    r.noalias() = S_ * (u - u_ref_);
    if (Jx) Jx->setZero();
    if (Ju) *Ju = S_;
  }

  /// The Gauss-Newton model without Ocp's generic products: 2 J'J = 2 S'S (formed by
  /// set_weight()), 2 J'r = 2 S r. The cost is evaluate()'s |r|^2 bit for bit.
  void add_gauss_newton(const NodeContext&, const Environment&, const State&, const Input& u,
                        NodeQuadratic<Model::nx, Model::nu>& out) const {
    Residual r;
    r.noalias() = S_ * (u - u_ref_);
    out.cost += r.squaredNorm();
    out.R += G_;
    out.r.noalias() += 2.0 * S_.transpose() * r;
  }

 private:
  Weight R_, S_;
  Weight G_;  // 2 S'S
  Input u_ref_;
};

}  // namespace sightline
