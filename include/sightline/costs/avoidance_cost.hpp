#pragma once
// Avoidance objective c_o = sum_i w_i / (d_i' W_i d_i + eps), d_i = p_WB - o_i(t) with o_i(t)
// predicted at constant velocity (paper Sec. II-C; eps keeps it finite at d = 0). As a
// residual: r_i = sqrt(w_i / q_i), q_i = d_i' W_i d_i + eps, one row per obstacle slot, zero
// for empty slots. With AvoidanceShape::inverse_squared it is the reference implementation's
// least-squares shape instead, residual 1/q_i with weight w_i: c_o = sum_i w_i / q_i^2,
// r_i = sqrt(w_i) / q_i, much steeper near the ellipsoid (docs/math.md, "Avoidance").

#include <cmath>
#include <string_view>

#include "sightline/costs/cost_term.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

/// The avoidance residual's shape, r_i = sqrt(w_i) q_i^(-a).
enum class AvoidanceShape {
  inverse,          ///< a = 1/2: c_o = sum w / q, the paper's
  inverse_squared,  ///< a = 1: c_o = sum w / q^2, the reference implementation's least squares
};

[[nodiscard]] constexpr std::string_view to_string(AvoidanceShape s) noexcept {
  switch (s) {
    case AvoidanceShape::inverse: return "inverse";
    case AvoidanceShape::inverse_squared: return "inverse_squared";
  }
  return "unknown";
}

class AvoidanceCost : public TermBase, public TermTypes<kMaxObstacles, 9, 4> {
 public:
  using Model = QuadrotorModel;
  using State = Model::State;
  using Input = Model::Input;

  /// eps [-]: regulariser of 1/q; q = 1 on the ellipsoid, so the cost at d = 0 is w / eps.
  explicit AvoidanceCost(double regularization = 0.01, AvoidanceShape shape = AvoidanceShape::inverse)
      : TermBase("avoidance") {
    set_regularization(regularization);
    set_shape(shape);
  }

  void set_regularization(double eps) {
    check::positive("AvoidanceCost.regularization", eps);
    eps_ = eps;
  }
  [[nodiscard]] double regularization() const noexcept { return eps_; }

  void set_shape(AvoidanceShape shape) {
    if (shape != AvoidanceShape::inverse && shape != AvoidanceShape::inverse_squared)
      throw InvalidArgument("AvoidanceCost.shape", fmt::format("{}", static_cast<int>(shape)),
                            "must be inverse or inverse_squared");
    shape_ = shape;
  }
  [[nodiscard]] AvoidanceShape shape() const noexcept { return shape_; }

  [[nodiscard]] bool active_at(const NodeContext& c) const noexcept { return !c.terminal; }

  /// H += scale sum_i r_i d^2 r_i / d(x, u)^2 at x (cost_term.hpp), in closed form: with
  /// q = d'Wd + eps and r = sqrt(w) q^(-a), dr/dq = -a r/q and d^2r/dq^2 = a (a + 1) r/q^2, so
  /// with dq/dp = 2 W d, d^2 r / dp^2 = 4 a (a + 1) r/q^2 (W d)(W d)' - 2 a r/q W (position
  /// block only): r d^2 r = r^2 / q (4 a (a + 1)/q (W d)(W d)' - 2 a W). The inverse shape
  /// (a = 1/2) gives r^2/q (3/q (W d)(W d)' - W); the squared one (a = 1) r^2/q (8/q (W d)(W d)' - 2 W).
  template <class Hessian>
  bool add_cost_curvature(const NodeContext& c, const Environment& env, const State& x, const Input&, double scale,
                          Hessian& H) const {
    const ObstacleSet& obs = env.obstacles;
    const double a = exponent();
    auto Hp = H.template block<3, 3>(Model::kPx, Model::kPx);
    for (int i = 0; i < obs.size(); ++i) {
      const Row o = row(c, obs, i, x);
      const double b = scale * o.r * o.r / o.q;
      Hp.noalias() += (4.0 * a * (a + 1.0) * b / o.q) * o.Wd * o.Wd.transpose();
      Hp.diagonal() -= (2.0 * a * b) * obs.weights(i);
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
  /// a in r = sqrt(w) q^(-a).
  [[nodiscard]] double exponent() const noexcept { return shape_ == AvoidanceShape::inverse ? 0.5 : 1.0; }

  /// Obstacle i at a node: W d, q = d'Wd + eps and r = sqrt(w) q^(-a), shared by the value,
  /// the Gauss-Newton model and the curvature.
  struct Row {
    Vector3 Wd;
    double q, r, a;
    /// (dr/dp)': dr/dp = -a r/q dq/dp, dq/dp = 2 W d.
    [[nodiscard]] Vector3 gradient() const { return (-2.0 * a * r / q) * Wd; }
  };
  Row row(const NodeContext& c, const ObstacleSet& obs, int i, const State& x) const {
    const Vector3 d = x.segment<3>(Model::kPx) - obs.predicted_position(i, c.t);
    Row o;
    o.Wd = obs.weights(i).cwiseProduct(d);
    o.q = d.dot(o.Wd) + eps_;
    o.a = exponent();
    // Written per shape so that the inverse one stays the paper's expression bit for bit.
    o.r = shape_ == AvoidanceShape::inverse ? std::sqrt(obs[i].weight / o.q) : std::sqrt(obs[i].weight) / o.q;
    return o;
  }

  double eps_ = 0.01;
  AvoidanceShape shape_ = AvoidanceShape::inverse;
};

}  // namespace sightline
