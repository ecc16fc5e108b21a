#pragma once
// Quadratic tracking of a reference on any model:
//   StateTrackingCost: (x - x_ref)' Q (x - x_ref) at every stage node and
//                      (x_N - x_ref)' Q_N (x_N - x_ref) at the terminal node, per-node reference;
//   InputTrackingCost: (u - u_ref)' R (u - u_ref) at every stage node.
// The paper's navigation and action costs are their instances on the quadrotor
// (navigation_cost.hpp, action_cost.hpp). Neither reads the shared scene.

#include <string>
#include <utility>
#include <vector>

#include "sightline/costs/cost_term.hpp"

namespace sightline {

template <int NX, int NU>
class StateTrackingCost : public TermBase, public TermTypes<NX, NX, NU> {
  using Types = TermTypes<NX, NX, NU>;

 public:
  using typename Types::JacobianU;
  using typename Types::JacobianX;
  using typename Types::Residual;
  using State = Vector<NX>;
  using Input = Vector<NU>;
  /// r is affine in (x, u): no curvature beyond Gauss-Newton (Ocp::add_curvature skips it).
  static constexpr bool linear_residual = true;
  using Weight = Matrix<NX, NX>;

  /// `class_name` prefixes the fields that errors name ("NavigationCost.Q").
  StateTrackingCost(std::string name, const Weight& Q, const Weight& QN, std::string class_name = "StateTrackingCost")
      : TermBase(std::move(name)), class_name_(std::move(class_name)), refs_(1, State::Zero()) {
    set_weights(Q, QN);
  }

  /// Called by the problem once: one reference per node 0..N (allocates; configuration time).
  void set_horizon(int N) {
    if (N < 1) throw InvalidArgument(field("horizon"), fmt::format("{}", N), "must be >= 1");
    refs_.assign(static_cast<std::size_t>(N) + 1, refs_.front());
  }
  [[nodiscard]] int horizon() const noexcept { return static_cast<int>(refs_.size()) - 1; }

  /// Validates both before changing anything: a rejected Q_N leaves the old Q in force.
  void set_weights(const Weight& Q, const Weight& QN) {
    const Weight S = weight_sqrt<NX>(field("Q"), Q);
    const Weight SN = weight_sqrt<NX>(field("Q_N"), QN);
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
    check::finite(field("x_ref"), x_ref);
    for (auto& r : refs_) r = x_ref;
  }
  /// The reference of node k (time-varying references).
  void set_reference(int k, const State& x_ref) {
    if (k < 0 || k >= static_cast<int>(refs_.size()))
      throw InvalidArgument(field("node"), fmt::format("{}", k), fmt::format("must lie in [0, {}]", refs_.size() - 1));
    check::finite(fmt::format("{}.x_ref[node {}]", class_name(), k), x_ref);
    refs_[static_cast<std::size_t>(k)] = x_ref;
  }
  [[nodiscard]] const State& reference(int k) const {
    return refs_[static_cast<std::size_t>(std::min(std::max(k, 0), horizon()))];
  }

  [[nodiscard]] bool active_at(const NodeContext&) const noexcept { return true; }

  void evaluate(const NodeContext& c, const State& x, const Input&, Residual& r, JacobianX* Jx, JacobianU* Ju) const {
    const Weight& S = c.terminal ? SN_ : S_;
    r.noalias() = S * (x - reference(c.k));
    if (Jx) *Jx = S;
    if (Ju) Ju->setZero();
  }

  /// The Gauss-Newton model without Ocp's generic products: J = S is fixed, so 2 J'J = 2 S'S
  /// was formed by set_weights(), and 2 J'r = 2 S r (S is symmetric). The cost is evaluate()'s
  /// |r|^2 bit for bit; the model agrees with the generic one to rounding.
  void add_gauss_newton(const NodeContext& c, const State& x, const Input&, NodeQuadratic<NX, NU>& out) const {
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
  [[nodiscard]] const std::string& class_name() const noexcept { return class_name_; }
  [[nodiscard]] std::string field(std::string_view f) const { return fmt::format("{}.{}", class_name_, f); }

  std::string class_name_;
  std::vector<State> refs_;
  Weight Q_, QN_, S_, SN_;
  GaussNewtonHessian stage_, terminal_;
};

template <int NX, int NU>
class InputTrackingCost : public TermBase, public TermTypes<NU, NX, NU> {
  using Types = TermTypes<NU, NX, NU>;

 public:
  using typename Types::JacobianU;
  using typename Types::JacobianX;
  using typename Types::Residual;
  using State = Vector<NX>;
  using Input = Vector<NU>;
  /// r is affine in (x, u): no curvature beyond Gauss-Newton (Ocp::add_curvature skips it).
  static constexpr bool linear_residual = true;
  using Weight = Matrix<NU, NU>;

  /// `class_name` prefixes the fields that errors name ("ActionCost.R").
  InputTrackingCost(std::string name, const Weight& R, const Input& u_ref, std::string class_name = "InputTrackingCost")
      : TermBase(std::move(name)), class_name_(std::move(class_name)) {
    set_weight(R);
    set_reference(u_ref);
  }

  void set_weight(const Weight& R) {
    S_ = weight_sqrt<NU>(class_name_ + ".R", R);
    R_ = R;
    G_ = 2.0 * S_.transpose() * S_;
  }
  [[nodiscard]] const Weight& R() const noexcept { return R_; }
  void set_reference(const Input& u_ref) {
    check::finite(class_name_ + ".u_ref", u_ref);
    u_ref_ = u_ref;
  }
  [[nodiscard]] const Input& reference() const noexcept { return u_ref_; }

  [[nodiscard]] bool active_at(const NodeContext& c) const noexcept { return !c.terminal; }

  void evaluate(const NodeContext&, const State&, const Input& u, Residual& r, JacobianX* Jx, JacobianU* Ju) const {
    r.noalias() = S_ * (u - u_ref_);
    if (Jx) Jx->setZero();
    if (Ju) *Ju = S_;
  }

  /// The Gauss-Newton model without Ocp's generic products: 2 J'J = 2 S'S (formed by
  /// set_weight()), 2 J'r = 2 S r. The cost is evaluate()'s |r|^2 bit for bit.
  void add_gauss_newton(const NodeContext&, const State&, const Input& u, NodeQuadratic<NX, NU>& out) const {
    Residual r;
    r.noalias() = S_ * (u - u_ref_);
    out.cost += r.squaredNorm();
    out.R += G_;
    out.r.noalias() += 2.0 * S_.transpose() * r;
  }

 private:
  std::string class_name_;
  Weight R_, S_;
  Weight G_;  // 2 S'S
  Input u_ref_;
};

}  // namespace sightline
