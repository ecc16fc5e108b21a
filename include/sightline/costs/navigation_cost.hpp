#pragma once
// Navigation objective c_n = (x - x_ref)' Q (x - x_ref) at every stage node and
// c_f = (x_N - x_ref)' Q_N (x_N - x_ref) at the terminal node, with a per-node reference.

#include <vector>

#include "sightline/costs/cost_term.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

class NavigationCost : public TermBase, public TermTypes<9, 9, 4> {
 public:
  using Model = QuadrotorModel;
  using State = Model::State;
  using Input = Model::Input;
  /// r is affine in (x, u): no curvature beyond Gauss-Newton (Ocp::add_curvature skips it).
  static constexpr bool linear_residual = true;
  using Weight = Matrix<9, 9>;

  /// Defaults: the reference's weights, 100 on every state at stages and at the end.
  static Weight default_Q() { return Weight::Identity() * 100.0; }
  static Weight default_QN() { return Weight::Identity() * 100.0; }

  explicit NavigationCost(const Weight& Q = default_Q(), const Weight& QN = default_QN())
      : TermBase("navigation"), refs_(1, State::Zero()) {
    set_weights(Q, QN);
  }

  /// Called by the problem once: one reference per node 0..N (allocates; configuration time).
  void set_horizon(int N) {
    if (N < 1) throw InvalidArgument("NavigationCost.horizon", fmt::format("{}", N), "must be >= 1");
    refs_.assign(static_cast<std::size_t>(N) + 1, refs_.front());
  }
  [[nodiscard]] int horizon() const noexcept { return static_cast<int>(refs_.size()) - 1; }

  /// Validates both before changing anything: a rejected Q_N leaves the old Q in force.
  void set_weights(const Weight& Q, const Weight& QN) {
    const Weight S = weight_sqrt<9>("NavigationCost.Q", Q);
    const Weight SN = weight_sqrt<9>("NavigationCost.Q_N", QN);
    S_ = S;
    SN_ = SN;
    Q_ = Q;
    QN_ = QN;
    stage_ = gauss_newton_hessian(S);
    terminal_ = gauss_newton_hessian(SN);
  }
  [[nodiscard]] const Weight& Q() const noexcept { return Q_; }
  [[nodiscard]] const Weight& QN() const noexcept { return QN_; }

  /// The same reference at every node.
  void set_reference(const State& x_ref) {
    check::finite("NavigationCost.x_ref", x_ref);
    for (auto& r : refs_) r = x_ref;
  }
  /// The reference of node k (time-varying references).
  void set_reference(int k, const State& x_ref) {
    if (k < 0 || k >= static_cast<int>(refs_.size()))
      throw InvalidArgument("NavigationCost.node", fmt::format("{}", k),
                            fmt::format("must lie in [0, {}]", refs_.size() - 1));
    check::finite(fmt::format("NavigationCost.x_ref[node {}]", k), x_ref);
    refs_[static_cast<std::size_t>(k)] = x_ref;
  }
  [[nodiscard]] const State& reference(int k) const {
    return refs_[static_cast<std::size_t>(std::min(std::max(k, 0), horizon()))];
  }

  [[nodiscard]] bool active_at(const NodeContext&) const noexcept { return true; }

  void evaluate(const NodeContext& c, const Environment&, const State& x, const Input&, Residual& r, JacobianX* Jx,
                JacobianU* Ju) const {
    const Weight& S = c.terminal ? SN_ : S_;
    r.noalias() = S * (x - reference(c.k));
    if (Jx) *Jx = S;
    if (Ju) Ju->setZero();
  }

  /// The Gauss-Newton model without Ocp's generic products: J = S is fixed, so 2 J'J = 2 S'S
  /// was formed by set_weights(), and 2 J'r = 2 S r (S is symmetric). The cost is evaluate()'s
  /// |r|^2 bit for bit; the model agrees with the generic one to rounding.
  void add_gauss_newton(const NodeContext& c, const Environment&, const State& x, const Input&,
                        NodeQuadratic<Model::nx, Model::nu>& out) const {
    const Weight& S = c.terminal ? SN_ : S_;
    const GaussNewtonHessian& G = c.terminal ? terminal_ : stage_;
    Residual r;
    if (G.diagonal) {  // S diagonal too: S d is its diagonal times d (the zeros add nothing)
      r = S.diagonal().cwiseProduct(x - reference(c.k));
      out.Q.diagonal() += G.H.diagonal();
      out.q += 2.0 * S.diagonal().cwiseProduct(r);
    } else {
      r.noalias() = S.lazyProduct(x - reference(c.k));
      out.Q += G.H;
      out.q.noalias() += 2.0 * S.transpose().lazyProduct(r);
    }
    out.cost += r.squaredNorm();
  }

 private:
  struct GaussNewtonHessian {
    Weight H;       // 2 S'S
    bool diagonal;  // S (so H) is diagonal exactly: the default and the paper's weights
  };
  static GaussNewtonHessian gauss_newton_hessian(const Weight& S) {
    Weight off = S;
    off.diagonal().setZero();
    return {2.0 * S.transpose() * S, off.isZero(0.0)};
  }

  std::vector<State> refs_;
  Weight Q_, QN_, S_, SN_;
  GaussNewtonHessian stage_, terminal_;
};

}  // namespace sightline
