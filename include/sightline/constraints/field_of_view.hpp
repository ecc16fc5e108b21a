#pragma once
// Keeps the target's projection inside the image, `margin` pixels from its border: two rows
// per node, |s_x| <= cols/2 - margin and |s_y| <= rows/2 - margin on the projection of
// core/projection.hpp (continued beyond the bearing alpha_0, so the rows stay C^1 when the
// target is far outside the image). The target is the shared scene's (Environment::target).

#include <algorithm>
#include <span>
#include <string_view>

#include "sightline/constraints/path_constraint.hpp"
#include "sightline/core/camera.hpp"
#include "sightline/core/environment.hpp"
#include "sightline/core/projection.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

struct FieldOfViewSettings {
  ConstraintMode mode = ConstraintMode::off;  ///< off by default: the perception cost already centres it
  double margin = 20.0;                       ///< distance kept from the image border [px]
  CameraParams camera{};                      ///< the camera whose image is meant
  SlackPenalty penalty{1e-1, 1e-3};           ///< per pixel of excursion (pixels are large units)

  void validate() const {
    if (mode != ConstraintMode::off && mode != ConstraintMode::hard && mode != ConstraintMode::soft)
      throw InvalidArgument("FieldOfViewSettings.mode", fmt::format("{}", static_cast<int>(mode)),
                            "must be off, hard or soft");
    camera.validate();
    check::non_negative("FieldOfViewSettings.margin", margin);
    if (2.0 * margin >= std::min(camera.cols, camera.rows))
      throw InvalidArgument("FieldOfViewSettings.margin", fmt::format("{}", margin), "leaves no image inside");
    penalty.validate("FieldOfViewSettings.penalty");
  }
};

class FieldOfView {
 public:
  using Model = QuadrotorModel;
  using State = Model::State;
  using Settings = FieldOfViewSettings;
  static constexpr int max_rows = 2;
  static constexpr int max_slacks = 2;
  static constexpr int max_two_sided_rows = 2;
  /// Bearing beyond which the rows use the continued projection (outside any image) [rad].
  static constexpr double kExtensionAngle = 1.2;

  explicit FieldOfView(const Settings& s = {}) { set_settings(s); }

  [[nodiscard]] std::string_view name() const noexcept { return "field_of_view"; }
  [[nodiscard]] const Settings& settings() const noexcept { return s_; }
  void set_settings(const Settings& s) {
    s.validate();
    s_ = s;
  }
  [[nodiscard]] ConstraintMode mode() const noexcept { return s_.mode; }
  [[nodiscard]] const SlackPenalty& slack_penalty() const noexcept { return s_.penalty; }
  [[nodiscard]] int slacks_in_use() const noexcept { return s_.mode == ConstraintMode::soft ? 2 : 0; }
  [[nodiscard]] int rows_in_use(const NodeContext&) const noexcept { return s_.mode == ConstraintMode::off ? 0 : 2; }

  template <class Rows>
  void append_rows(const NodeContext&, const Environment& env, const State& x, Rows& rows, int slack_offset,
                   bool jacobian) const {
    if (s_.mode == ConstraintMode::off) return;
    Matrix<2, Model::nx> Js;
    const TargetProjection pr = project_target(s_.camera, x, env.target, kExtensionAngle, jacobian ? &Js : nullptr);
    const double lim[2] = {0.5 * s_.camera.cols - s_.margin, 0.5 * s_.camera.rows - s_.margin};
    for (int a = 0; a < 2; ++a) {
      const int r = rows.add(pr.s[a], -lim[a], lim[a], s_.mode == ConstraintMode::soft ? slack_offset + a : -1);
      if (jacobian) rows.J.row(r) = Js.row(a);
    }
  }

  /// The pinhole part in closed form (add_projection_curvature); the continued projection's
  /// curvature is left to differences.
  template <class Hessian>
  void add_row_curvature(const NodeContext&, const Environment& env, const State& x, std::span<double> y,
                         Hessian& H) const {
    if (s_.mode == ConstraintMode::off) return;
    const Vector2 rho(y[0], y[1]);
    if (rho.isZero(0.0) || add_projection_curvature(s_.camera, x, env.target, kExtensionAngle, rho, H))
      y[0] = y[1] = 0.0;
  }

 private:
  Settings s_;
};

}  // namespace sightline
