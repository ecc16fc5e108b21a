#pragma once
// The target's pinhole projection into the vehicle's camera and its first and second
// derivatives in the state: the geometry the perception cost and the field-of-view constraint
// share. Beyond a bearing angle alpha_0 from the optical axis (the target far outside the
// image, on or behind the camera plane) the projection is continued along its tangent in
// alpha, so it stays finite, C^1, and grows monotonically until the target is straight behind
// (docs/math.md, "Perception").

#include <algorithm>
#include <cmath>
#include <type_traits>

#include <Eigen/Geometry>  // cross()

#include "sightline/core/camera.hpp"
#include "sightline/core/trig.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

/// The target in the camera: p_CL, its image coordinates s relative to the centre, and
/// ds/dx when asked.
struct TargetProjection {
  Vector3 p_CL = Vector3::Zero();  ///< target in the camera frame [m]
  Vector2 s = Vector2::Zero();     ///< image coordinates relative to the centre [px]
  bool extended = false;           ///< true beyond alpha_0: s is the continued projection
  /// Angle between the optical axis and the target [rad], atan2(|(X, Y)|, Z) of p_CL.
  /// Computed when asked: the projection itself needs it only beyond alpha_0.
  [[nodiscard]] double bearing() const { return std::atan2(std::hypot(p_CL.x(), p_CL.y()), p_CL.z()); }
};

/// Whether p_CL (camera frame) lies in the pinhole region, bearing <= alpha_0 < pi/2: Z > 0
/// and Z / |p_CL| >= cos(alpha_0), without the atan2 of the bearing.
inline bool in_pinhole_region(const Vector3& p_CL, double cos_extension_angle) {
  const double X = p_CL.x(), Y = p_CL.y(), Z = p_CL.z();
  return Z > 0.0 && Z * Z >= cos_extension_angle * cos_extension_angle * (X * X + Y * Y + Z * Z);
}

/// Projects `target` (world) into the camera of a vehicle in state x. `extension_angle` is
/// alpha_0 in (0, pi/2). With J non-null, writes ds/dx (2 x 9; velocity columns zero).
inline TargetProjection project_target(const CameraParams& cam, const QuadrotorModel::State& x, const Vector3& target,
                                       double extension_angle, Matrix<2, 9>* J = nullptr) {
  using M = QuadrotorModel;
  const auto [sr, cr] = sin_cos(x[M::kRoll]);
  const auto [sp, cp] = sin_cos(x[M::kPitch]);
  const auto [sy, cy] = sin_cos(x[M::kYaw]);
  Matrix3 R;  // R_WB = Rz(psi) Ry(theta) Rx(phi)
  R << cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,  //
      sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,   //
      -sp, cp * sr, cp * cr;
  const Vector3 b = R.transpose() * (target - x.segment<3>(M::kPx));  // target in the body frame
  TargetProjection out;
  out.p_CL.noalias() = cam.R_BC.transpose() * (b - cam.p_BC);
  const double X = out.p_CL.x(), Y = out.p_CL.y(), Z = out.p_CL.z();
  const double c0 = sin_cos(extension_angle).cos;

  // ds/dp_CL (2 x 3), before the focal lengths.
  Matrix<2, 3> D;
  if (in_pinhole_region(out.p_CL, c0)) {
    const double iz = 1.0 / Z;  // Z >= |p_CL| cos(alpha_0) > 0 here
    out.s = Vector2(cam.fx * X * iz, cam.fy * Y * iz);
    D << iz, 0.0, -X * iz * iz,  //
        0.0, iz, -Y * iz * iz;
  } else if (const double bearing = out.bearing(); !(Z > 0.0) && bearing <= extension_angle) {
    // The target exactly at the camera centre (p_CL = 0): no direction, so no residual and no
    // gradient (1/Z made the cost NaN and every QP fail; found by the soak, docs/reliability.md).
    out.s.setZero();
    D.setZero();
  } else {
    out.extended = true;
    const double rho = std::hypot(X, Y);
    const double slope = 1.0 / (c0 * c0);  // d tan(alpha)/d alpha at alpha_0
    const double T = std::tan(extension_angle) + slope * (bearing - extension_angle);
    // Straight behind (rho = 0) the direction is undefined; pick the image x axis there.
    const double rs = std::max(rho, 1e-12);
    const Vector2 n = rho > 1e-12 ? Vector2(X / rs, Y / rs) : Vector2(1.0, 0.0);
    out.s = Vector2(cam.fx * n.x() * T, cam.fy * n.y() * T);
    const double r2 = rho * rho + Z * Z;
    const Eigen::Matrix2d dn = (Eigen::Matrix2d::Identity() - n * n.transpose()) / rs;
    D.leftCols<2>() = dn * T + (slope * Z / r2) * n * n.transpose();
    D.col(2) = -(slope * rho / r2) * n;
  }
  if (J) {
    D.row(0) *= cam.fx;
    D.row(1) *= cam.fy;
    const Matrix<2, 3> DC = D * cam.R_BC.transpose();  // ds/db
    set_zero(*J);
    J->block<2, 3>(0, M::kPx).noalias() = -DC * R.transpose();
    // d b / d angle = b x axis, with axis e_x (roll), Rx(phi)' e_y (pitch), R' e_z (yaw).
    const Vector3 ax_roll = Vector3::UnitX();
    const Vector3 ax_pitch(0.0, cr, -sr);
    const Vector3 ax_yaw = R.row(2).transpose();
    J->col(M::kRoll).noalias() = DC * b.cross(ax_roll);
    J->col(M::kPitch).noalias() = DC * b.cross(ax_pitch);
    J->col(M::kYaw).noalias() = DC * b.cross(ax_yaw);
  }
  return out;
}

/// H += d^2 (rho . s) / dx^2 (s = (s_x, s_y) of project_target) over the 9 states, in closed
/// form where the projection is the pinhole one (bearing <= extension_angle, Z > 0). Returns
/// false, leaving H untouched, beyond it (the continued projection: callers difference its
/// Jacobian instead). docs/math.md, "Perception curvature":
///   rho.s = phi(P) = (rho_x f_x X + rho_y f_y Y) / Z,  P = R_BC' (b - p_BC),  b = R' (t - p),
///   d^2 = Jb' (R_BC phi'' R_BC') Jb + d^2 (beta' b),  beta = R_BC phi',
/// and beta' b = beta' R' (t - p) is differentiated through R = Rz(psi) Ry(theta) Rx(phi).
/// phi'' = u e_z' + e_z u' has rank two, so the first part is m n' + n m' with m = Jb' R_BC u
/// and n = Jb' R_BC e_z; the second part's terms (t - p)' (d^2 R) beta are dot products in the
/// body frame.
/// rho_of(s) gives rho from the pinhole image coordinates s at x, for a weight that depends on
/// them (a cost's residual, PerceptionCost::add_cost_curvature); the overload below takes a
/// fixed rho (the field-of-view rows' multipliers).
template <class Hessian, class RhoOf>
  requires std::is_invocable_r_v<Vector2, RhoOf, const Vector2&>
bool add_projection_curvature(const CameraParams& cam, const QuadrotorModel::State& x, const Vector3& target,
                              double extension_angle, RhoOf&& rho_of, Hessian& H) {
  using M = QuadrotorModel;
  // Named doubles, not structured bindings: a lambda below captures them, which Clang 14 (the
  // fuzzers' compiler) does not support.
  const SinCos roll = sin_cos(x[M::kRoll]), pitch = sin_cos(x[M::kPitch]), yaw = sin_cos(x[M::kYaw]);
  const double sr = roll.sin, cr = roll.cos, sp = pitch.sin, cp = pitch.cos, sy = yaw.sin, cy = yaw.cos;
  Matrix3 R;  // R_WB = Rz(psi) Ry(theta) Rx(phi), as in project_target
  R << cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,  //
      sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,   //
      -sp, cp * sr, cp * cr;
  const Vector3 d = target - x.segment<3>(M::kPx);
  const Vector3 b = R.transpose() * d;
  const Vector3 P = cam.R_BC.transpose() * (b - cam.p_BC);
  const double X = P.x(), Y = P.y(), Z = P.z();
  if (!in_pinhole_region(P, sin_cos(extension_angle).cos)) return false;
  const double iz = 1.0 / Z;
  const Vector2 rho = rho_of(Vector2(cam.fx * X * iz, cam.fy * Y * iz));
  const double ax = rho.x() * cam.fx, ay = rho.y() * cam.fy;
  const double num = ax * X + ay * Y;
  // phi' and phi'' = u e_z' + e_z u' over P: (X, Z) and (Y, Z) entries -a / Z^2, (Z, Z) 2 num / Z^3.
  const Vector3 grad(ax * iz, ay * iz, -num * iz * iz);
  const Vector3 u(-ax * iz * iz, -ay * iz * iz, num * iz * iz * iz);
  const Vector3 beta = cam.R_BC * grad;  // d phi / db
  // Jb' w for Jb = db/d(p, phi, theta, psi) = [-R', b x e_x, b x Rx' e_y, b x R' e_z]:
  // (-R w, e_x . (w x b), Rx' e_y . (w x b), R' e_z . (w x b)).
  const Vector3 pitch_axis(0.0, cr, -sr), yaw_axis = R.row(2).transpose();
  const auto jb_transposed = [&](const Vector3& w) {
    Vector<6> out;
    out.head<3>().noalias() = -(R * w);
    const Vector3 wb = w.cross(b);
    out[3] = wb.x();
    out[4] = pitch_axis.dot(wb);
    out[5] = yaw_axis.dot(wb);
    return out;
  };
  const Vector<6> m = jb_transposed(cam.R_BC * u), n = jb_transposed(cam.R_BC.col(2));
  Matrix<6, 6> Hv = m * n.transpose() + n * m.transpose();
  // d^2 (beta' R' d) at fixed beta, d = t - p: the p-p block is zero; p-angle: -(dR/da) beta,
  // with dR/dphi = R [e_x]x, dR/dtheta = Rz Ry [e_y]x Rx, dR/dpsi = [e_z]x R; angle-angle:
  // d' (d^2 R / da db) beta, where d' R v = b' v, d' Rz Ry v = (Rx b)' v and
  // d' ([e_z]x v) = (d x e_z)' v.
  Matrix3 Rzy;  // Rz(psi) Ry(theta)
  Rzy << cy * cp, -sy, cy * sp,  //
      sy * cp, cy, sy * sp,      //
      -sp, 0.0, cp;
  const auto rot_x = [&](const Vector3& v) { return Vector3(v.x(), cr * v.y() - sr * v.z(), sr * v.y() + cr * v.z()); };
  const auto ex_cross = [](const Vector3& v) { return Vector3(0.0, -v.z(), v.y()); };
  const auto ey_cross = [](const Vector3& v) { return Vector3(v.z(), 0.0, -v.x()); };
  const auto ez_cross = [](const Vector3& v) { return Vector3(-v.y(), v.x(), 0.0); };
  const Vector3 ex_b = ex_cross(beta);          // [e_x]x beta
  const Vector3 ey_bx = ey_cross(rot_x(beta));  // [e_y]x Rx beta
  const Vector3 dR_r = R * ex_b;                // dR/dphi beta
  const Vector3 dR_p = Rzy * ey_bx;             // dR/dtheta beta
  const Vector3 dR_y = ez_cross(R * beta);      // dR/dpsi beta
  Hv.block<3, 1>(0, 3) -= dR_r;
  Hv.block<3, 1>(0, 4) -= dR_p;
  Hv.block<3, 1>(0, 5) -= dR_y;
  Hv.block<1, 3>(3, 0) -= dR_r.transpose();
  Hv.block<1, 3>(4, 0) -= dR_p.transpose();
  Hv.block<1, 3>(5, 0) -= dR_y.transpose();
  const Vector3 rx_b = rot_x(b);         // (Rz Ry)' d
  const Vector3 dz(d.y(), -d.x(), 0.0);  // d x e_z
  const double rr = b.dot(ex_cross(ex_b));
  const double rp = rx_b.dot(ey_cross(rot_x(ex_b)));
  const double pp = rx_b.dot(ey_cross(ey_bx));
  const double ry = dz.dot(dR_r), py = dz.dot(dR_p), yy = dz.dot(dR_y);
  Hv(3, 3) += rr;
  Hv(4, 4) += pp;
  Hv(5, 5) += yy;
  Hv(3, 4) += rp;
  Hv(4, 3) += rp;
  Hv(3, 5) += ry;
  Hv(5, 3) += ry;
  Hv(4, 5) += py;
  Hv(5, 4) += py;
  // v = (p, phi, theta, psi) are the states 0..2 and 6..8.
  H.template block<3, 3>(M::kPx, M::kPx) += Hv.topLeftCorner<3, 3>();
  H.template block<3, 3>(M::kPx, M::kRoll) += Hv.topRightCorner<3, 3>();
  H.template block<3, 3>(M::kRoll, M::kPx) += Hv.bottomLeftCorner<3, 3>();
  H.template block<3, 3>(M::kRoll, M::kRoll) += Hv.bottomRightCorner<3, 3>();
  return true;
}

template <class Hessian>
bool add_projection_curvature(const CameraParams& cam, const QuadrotorModel::State& x, const Vector3& target,
                              double extension_angle, const Vector2& rho, Hessian& H) {
  return add_projection_curvature(cam, x, target, extension_angle, [&](const Vector2&) { return rho; }, H);
}

}  // namespace sightline
