#pragma once
// Avoidance objective c_o = sum_i w_i / (d_i' W_i d_i + eps), d_i = p_WB - o_i(t) with o_i(t)
// predicted at constant velocity (paper Sec. II-C; eps keeps it finite at d = 0). As a
// residual: r_i = sqrt(w_i / (q_i + eps)), one row per obstacle slot, zero for empty slots.

#include <cmath>

#include "sightline/costs/cost_term.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

class AvoidanceCost : public TermBase, public TermTypes<kMaxObstacles, 9, 4> {
 public:
  using Model = QuadrotorModel;
  using State = Model::State;
  using Input = Model::Input;

  /// eps [-]: regulariser of 1/q; q = 1 on the ellipsoid, so the cost at d = 0 is w / eps.
  explicit AvoidanceCost(double regularization = 0.01) : TermBase("avoidance") { set_regularization(regularization); }

  void set_regularization(double eps) {
    check::positive("AvoidanceCost.regularization", eps);
    eps_ = eps;
  }
  [[nodiscard]] double regularization() const noexcept { return eps_; }

  [[nodiscard]] bool active_at(const NodeContext& c) const noexcept { return !c.terminal; }

  /// H += scale sum_i r_i d^2 r_i / d(x, u)^2 at x (cost_term.hpp), in closed form: with
  /// q = d'Wd + eps and r = sqrt(w / q), d^2 r / dp^2 = 3 r/q^2 (W d)(W d)' - r/q W (position
  /// block only), so r d^2 r = r^2 / q (3/q (W d)(W d)' - W).
  template <class Hessian>
  bool add_cost_curvature(const NodeContext& c, const Environment& env, const State& x, const Input&, double scale,
                          Hessian& H) const {
    const ObstacleSet& obs = env.obstacles;
    auto Hp = H.template block<3, 3>(Model::kPx, Model::kPx);
    for (int i = 0; i < obs.size(); ++i) {
      const Row o = row(c, obs, i, x);
      const double a = scale * o.r * o.r / o.q;
      Hp.noalias() += (3.0 * a / o.q) * o.Wd * o.Wd.transpose();
      Hp.diagonal() -= a * obs.weights(i);
    }
    return true;
  }

  void evaluate(const NodeContext& c, const Environment& env, const State& x, const Input&, Residual& r,
                JacobianX* Jx, JacobianU* Ju) const {
    r.setZero();
    if (Jx) Jx->setZero();
    if (Ju) Ju->setZero();
    const ObstacleSet& obs = env.obstacles;
    for (int i = 0; i < obs.size(); ++i) {
      const Row o = row(c, obs, i, x);
      r[i] = o.r;
      if (Jx) Jx->block<1, 3>(i, Model::kPx) = o.gradient().transpose();
    }
  }

  /// out += the Gauss-Newton model of the residual above (cost_term.hpp). J is zero outside
  /// the position columns, so only q_p and the 3 x 3 block Q_pp change: sums over the
  /// obstacles in use of g_i r_i and g_i g_i', g_i = (dr_i/dp)', where the generic model
  /// would form the products of the 8 x 9 J of all slots.
  void add_gauss_newton(const NodeContext& c, const Environment& env, const State& x, const Input&,
                        NodeQuadratic<Model::nx, Model::nu>& out) const {
    const ObstacleSet& obs = env.obstacles;
    Residual r = Residual::Zero();
    Vector3 Jtr = Vector3::Zero();
    Matrix3 JtJ = Matrix3::Zero();
    for (int i = 0; i < obs.size(); ++i) {
      const Row o = row(c, obs, i, x);
      const Vector3 g = o.gradient();
      r[i] = o.r;
      Jtr += r[i] * g;
      JtJ.noalias() += g * g.transpose();
    }
    out.cost += r.squaredNorm();  // as the generic model sums it
    out.q.segment<3>(Model::kPx) += 2.0 * Jtr;
    out.Q.block<3, 3>(Model::kPx, Model::kPx) += 2.0 * JtJ;
  }

 private:
  /// Obstacle i at a node: W d, q = d'Wd + eps and r = sqrt(w / q), shared by the value, the
  /// Gauss-Newton model and the curvature.
  struct Row {
    Vector3 Wd;
    double q, r;
    /// (dr/dp)': dr/dp = -1/2 sqrt(w) q^{-3/2} dq/dp, dq/dp = 2 W d.
    [[nodiscard]] Vector3 gradient() const { return (-r / q) * Wd; }
  };
  Row row(const NodeContext& c, const ObstacleSet& obs, int i, const State& x) const {
    const Vector3 d = x.segment<3>(Model::kPx) - obs.predicted_position(i, c.t);
    Row o;
    o.Wd = obs.weights(i).cwiseProduct(d);
    o.q = d.dot(o.Wd) + eps_;
    o.r = std::sqrt(obs[i].weight / o.q);
    return o;
  }

  double eps_ = 0.01;
};

}  // namespace sightline
