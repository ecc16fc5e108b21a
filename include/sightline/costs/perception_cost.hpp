#pragma once
// Perception objective c_p = s' H s, H = h diag(1/f_c, 1/f_r) (paper Sec. II-B): s is the
// target's projection relative to the image centre (core/projection.hpp), continued beyond
// the bearing alpha_0 so the residual stays finite and C^1 (docs/math.md, "Perception").

#include <cmath>

#include "sightline/core/camera.hpp"
#include "sightline/core/projection.hpp"
#include "sightline/costs/cost_term.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

struct PerceptionParams {
  CameraParams camera{};
  /// h [1/px]: 7.49 makes h/f_c * f_x^2 = 2000, the reference's weight on x/z.
  double h = 7.49;
  /// h at the terminal node [1/px]: the reference's 100 on x/z.
  double h_terminal = 0.3745;
  /// alpha_0 [rad]: where the projection is continued along its tangent (beyond the image).
  double extension_angle = 1.2;

  void validate() const {
    camera.validate();
    check::non_negative("PerceptionCost.h", h);
    check::non_negative("PerceptionCost.h_terminal", h_terminal);
    if (!(extension_angle > 0.0 && extension_angle < 1.5))
      throw InvalidArgument("PerceptionCost.extension_angle", fmt::format("{}", extension_angle),
                            "must lie in (0, 1.5) rad");
  }
};

class PerceptionCost : public TermBase, public TermTypes<2, 9, 4> {
 public:
  using Model = QuadrotorModel;
  using State = Model::State;
  using Input = Model::Input;

  using Params = PerceptionParams;

  explicit PerceptionCost(const Params& p = Params{}) : TermBase("perception") { set_params(p); }

  void set_params(const Params& p) {
    p.validate();
    p_ = p;
    sqrt_stage_ = Vector2(std::sqrt(p.h / p.camera.cols), std::sqrt(p.h / p.camera.rows));
    sqrt_terminal_ = Vector2(std::sqrt(p.h_terminal / p.camera.cols), std::sqrt(p.h_terminal / p.camera.rows));
  }
  [[nodiscard]] const Params& params() const noexcept { return p_; }

  [[nodiscard]] bool active_at(const NodeContext&) const noexcept { return true; }

  /// H += scale sum_i r_i d^2 r_i / d(x, u)^2 at x (cost_term.hpp) in closed form where the
  /// projection is the pinhole one, with r = w s from the same projection (no separate
  /// evaluate()); false (H untouched) beyond the extension angle.
  template <class Hessian>
  bool add_cost_curvature(const NodeContext& c, const Environment& env, const State& x, const Input&, double scale,
                          Hessian& H) const {
    const Vector2& w = c.terminal ? sqrt_terminal_ : sqrt_stage_;
    const Vector2 ww = scale * w.cwiseProduct(w);  // r_i d^2 r_i = w_i^2 s_i d^2 s_i
    return add_projection_curvature(
        p_.camera, x, env.target, p_.extension_angle, [&](const Vector2& s) { return Vector2(ww.cwiseProduct(s)); },
        H);
  }

  void evaluate(const NodeContext& c, const Environment& env, const State& x, const Input&, Residual& r,
                JacobianX* Jx, JacobianU* Ju) const {
    const Vector2& w = c.terminal ? sqrt_terminal_ : sqrt_stage_;
    const TargetProjection pr = project_target(p_.camera, x, env.target, p_.extension_angle, Jx);
    r = w.cwiseProduct(pr.s);
    if (Jx) *Jx = w.asDiagonal() * (*Jx);
    if (Ju) Ju->setZero();
  }

  /// out += the Gauss-Newton model of the residual above (cost_term.hpp). The projection
  /// depends on the position and the attitude only: J's velocity columns and Ju are zero, so
  /// only those two 3 x 3 blocks of J enter 2 J'J and 2 J'r (the generic model forms the
  /// 9 x 9 product).
  void add_gauss_newton(const NodeContext& c, const Environment& env, const State& x, const Input& u,
                        NodeQuadratic<Model::nx, Model::nu>& out) const {
    Residual r;
    JacobianX J;
    evaluate(c, env, x, u, r, &J, nullptr);
    out.cost += r.squaredNorm();
    const Matrix<2, 3> Jp = J.template middleCols<3>(Model::kPx);
    const Matrix<2, 3> Ja = J.template middleCols<3>(Model::kRoll);
    out.q.template segment<3>(Model::kPx).noalias() += 2.0 * Jp.transpose() * r;
    out.q.template segment<3>(Model::kRoll).noalias() += 2.0 * Ja.transpose() * r;
    const Matrix3 pa = 2.0 * Jp.transpose().lazyProduct(Ja);
    out.Q.template block<3, 3>(Model::kPx, Model::kPx).noalias() += 2.0 * Jp.transpose().lazyProduct(Jp);
    out.Q.template block<3, 3>(Model::kPx, Model::kRoll) += pa;
    out.Q.template block<3, 3>(Model::kRoll, Model::kPx) += pa.transpose();
    out.Q.template block<3, 3>(Model::kRoll, Model::kRoll).noalias() += 2.0 * Ja.transpose().lazyProduct(Ja);
  }

 private:
  Params p_;
  Vector2 sqrt_stage_, sqrt_terminal_;
};

}  // namespace sightline
