#pragma once
// The paper's 9-state, 4-input multirotor model (Sec. II-A, eq. (2)): point-mass translation
// driven by mass-normalised thrust, first-order roll and pitch response, integrated yaw rate.

#include <array>
#include <cmath>

#include "sightline/core/error.hpp"
#include "sightline/core/trig.hpp"
#include "sightline/core/types.hpp"

namespace sightline {

/// Parameters of the NMPC's internal model. Defaults: the reference implementation.
struct QuadrotorParams {
  double gravity = kGravity;  ///< gravitational acceleration g [m/s^2]
  double tau_roll = 0.15;     ///< roll time constant tau_phi [s]
  double tau_pitch = 0.15;    ///< pitch time constant tau_theta [s]
  double k_roll = 1.1;        ///< roll command gain k_phi [-]
  double k_pitch = 1.1;       ///< pitch command gain k_theta [-]

  void validate() const {
    check::positive("QuadrotorParams.gravity", gravity);
    check::positive("QuadrotorParams.tau_roll", tau_roll);
    check::positive("QuadrotorParams.tau_pitch", tau_pitch);
    check::positive("QuadrotorParams.k_roll", k_roll);
    check::positive("QuadrotorParams.k_pitch", k_pitch);
  }
};

/// x = (p_x, p_y, p_z, v_x, v_y, v_z, phi, theta, psi) in the world frame (z up);
/// u = (t, phi_cmd, theta_cmd, psi_dot_cmd), t the mass-normalised thrust [m/s^2].
/// Attitude is Z-Y-X Euler: R_WB = Rz(psi) Ry(theta) Rx(phi).
class QuadrotorModel {
 public:
  static constexpr int nx = 9;
  static constexpr int nu = 4;
  /// The positions (the first three states) do not enter f: Rk4 propagates only the other
  /// columns of the sensitivity (and checks this at every stage).
  static constexpr int ignored_leading_states = 3;
  using State = Vector<nx>;
  using Input = Vector<nu>;
  using StateJacobian = Matrix<nx, nx>;
  using InputJacobian = Matrix<nx, nu>;

  /// Named state indices (the paper's symbols in comments).
  enum StateIndex : int {
    kPx = 0, kPy, kPz,  ///< p_WB [m]
    kVx, kVy, kVz,      ///< v_WB [m/s]
    kRoll, kPitch, kYaw ///< phi, theta, psi [rad]
  };
  /// Named input indices, thrust first as in the paper.
  enum InputIndex : int {
    kThrust = 0,  ///< t [m/s^2]
    kRollCmd,     ///< phi_cmd [rad]
    kPitchCmd,    ///< theta_cmd [rad]
    kYawRateCmd   ///< psi_dot_cmd [rad/s]
  };

  explicit QuadrotorModel(const QuadrotorParams& params = {}) : p_(params) { p_.validate(); }

  [[nodiscard]] const QuadrotorParams& params() const noexcept { return p_; }

  /// The input that holds a level hover: (g, 0, 0, 0).
  [[nodiscard]] Input hover_input() const {
    Input u = Input::Zero();
    u[kThrust] = p_.gravity;
    return u;
  }

  /// The reference's run-time input box: t in [5, 20] m/s^2, roll and pitch commands in
  /// [-0.45, 0.45] rad, yaw rate in [-1, 1] rad/s.
  [[nodiscard]] static Input input_lower_bound() { return Input(5.0, -0.45, -0.45, -1.0); }
  [[nodiscard]] static Input input_upper_bound() { return Input(20.0, 0.45, 0.45, 1.0); }

  /// xdot = f(x, u).
  void dynamics(const State& x, const Input& u, State& xdot) const {
    const Trig c(x);
    rates(x, u, thrust_direction(c), xdot);
  }

  /// xdot = f(x, u) with A = df/dx and B = df/du (analytic).
  void dynamics(const State& x, const Input& u, State& xdot, StateJacobian& A, InputJacobian& B) const {
    const Trig c(x);
    const Vector3 z = thrust_direction(c);
    rates(x, u, z, xdot);
    A.setZero();
    A.block<3, 3>(kPx, kVx).setIdentity();
    A.block<3, 3>(kVx, kRoll) = thrust_direction_jacobian(c, z, u[kThrust]);
    A(kRoll, kRoll) = -1.0 / p_.tau_roll;
    A(kPitch, kPitch) = -1.0 / p_.tau_pitch;

    B.setZero();
    B.block<3, 1>(kVx, kThrust) = z;
    B(kRoll, kRollCmd) = p_.k_roll / p_.tau_roll;
    B(kPitch, kPitchCmd) = p_.k_pitch / p_.tau_pitch;
    B(kYaw, kYawRateCmd) = 1.0;
  }

  /// The variables of z = (x, u) that f depends on nonlinearly: roll, pitch, yaw and thrust
  /// (as indices into z). Every other second derivative of f is zero.
  static constexpr std::array<int, 4> curvature_variables{kRoll, kPitch, kYaw, nx + kThrust};
  using Curvature = Matrix<4, 4>;

  /// H = sum_i w_i d^2 f_i / dz^2 over curvature_variables. Only the thrust term t R_WB e_z is
  /// nonlinear: w_v' f_v = t g(phi, theta, psi), g = w_v . R_WB e_z, so H = [t g'' g'; g' 0].
  void dynamics_curvature(const State& x, const Input& u, const State& w, Curvature& H) const {
    const Trig c(x);
    thrust_curvature(c, thrust_direction(c), u[kThrust], w.segment<3>(kVx), H);
  }

  /// One RK4 step of length h with its sensitivities A = dPhi/dx, B = dPhi/du, by the model's
  /// structure instead of propagating sensitivity columns through the stages (Rk4 takes it when
  /// a model has it). In every stage the attitude's sensitivities are diagonal (first-order
  /// roll and pitch, integrated yaw rate: each angle depends on itself and its command only), the
  /// thrust direction z depends on the attitude alone, and the velocities and positions follow
  /// linearly. So a stage's Jacobian of the velocity rates is t Z_a diag(.) on the angle and
  /// command columns and z on the thrust column (Z_a = dz/d(phi, theta, psi)), that of the
  /// position rates is the previous stage's velocity sensitivity, and the rest is scalars:
  /// about a third of the arithmetic of the generic propagation, and no 9 x 9 stage Jacobian.
  /// x_next is bitwise Rk4::integrate's (the stages are dynamics()'s own rates(), summed in
  /// Rk4's order); A and B are the generic propagation's to round-off
  /// (tests/models/test_quadrotor_model.cpp).
  void rk4_step(const State& x, const Input& u, double h, State& x_next, StateJacobian& A, InputJacobian& B) const {
    rk4_stages(x, u, h, x_next, A, B, [](int, const Trig&, const Vector3&, const Vector3&, const Vector3&) {});
  }

  /// The Hessian over z = (x, u), 13 x 13.
  using StepHessian = Matrix<nx + nu, nx + nu>;

  /// rk4_step() and H += d^2 (lambda' Phi) / dz^2 in one pass: RK4's second-order adjoint
  /// (Rk4::curvature) written for the model's structure (Rk4 takes it for one substep). Only
  /// the velocity rates t z(phi, theta, psi) are nonlinear, and the positions do not enter f, so
  /// the adjoint of stage j's velocity rates is closed form, h/6 (w_j lambda_v + c_{j+1}
  /// w_{j+1} lambda_p), with no backward pass; the stage's curvature acts on the angles and the
  /// thrust, whose sensitivities are rk4_step()'s diagonals. So H gains only its block over
  /// (phi, theta, psi, t, commands), the last 7 rows and columns, by diagonal scalings of the
  /// stage's dynamics_curvature(). The trigonometry is the forward stage's. x_next, A and B are
  /// rk4_step()'s bitwise; H is the generic pass's to round-off
  /// (tests/models/test_quadrotor_model.cpp).
  void rk4_step(const State& x, const Input& u, double h, State& x_next, StateJacobian& A, InputJacobian& B,
                const State& lambda, StepHessian& H) const {
    const double t = u[kThrust];
    const double h6 = h / 6.0;
    const Vector3 lp = lambda.segment<3>(kPx), lv = lambda.segment<3>(kVx);
    // Sums over the stages: (angle, angle), (angle, command), (command, command) blocks and
    // the (angle, thrust), (command, thrust) columns; (thrust, thrust) stays zero.
    Matrix<3, 3> Haa = Matrix<3, 3>::Zero(), Hac = Matrix<3, 3>::Zero(), Hcc = Matrix<3, 3>::Zero();
    Vector3 hat = Vector3::Zero(), hct = Vector3::Zero();
    rk4_stages(x, u, h, x_next, A, B,
               [&](int j, const Trig& s, const Vector3& z, const Vector3& alpha, const Vector3& gamma) {
                 // The adjoint of k_j's velocity rows: h w_j / 6 lambda_v from the sum, plus
                 // c_{j+1} times stage j+1's argument adjoint, whose velocity part is that
                 // stage's position adjoint h w_{j+1} / 6 lambda_p (p' = v; p enters nothing).
                 Vector3 wv = (h6 * kRk4Weights[j]) * lv;
                 if (j < 3) wv += (stage_offset(j + 1, h) * h6 * kRk4Weights[j + 1]) * lp;
                 Curvature C;
                 thrust_curvature(s, z, t, wv, C);
                 const Matrix<3, 3> Ma = C.topLeftCorner<3, 3>() * alpha.asDiagonal();
                 const Matrix<3, 3> Mc = C.topLeftCorner<3, 3>() * gamma.asDiagonal();
                 Haa.noalias() += alpha.asDiagonal() * Ma;
                 Hac.noalias() += alpha.asDiagonal() * Mc;
                 Hcc.noalias() += gamma.asDiagonal() * Mc;
                 hat += alpha.cwiseProduct(C.col(3).head<3>());
                 hct += gamma.cwiseProduct(C.col(3).head<3>());
               });
    // z = (x, u): angles kRoll.. (6..8), thrust nx (9), commands nx + 1.. (10..12).
    constexpr int a = kRoll, th = nx + kThrust, cm = nx + kRollCmd;
    H.block<3, 3>(a, a) += Haa;
    H.block<3, 3>(a, cm) += Hac;
    H.block<3, 3>(cm, a) += Hac.transpose();
    H.block<3, 3>(cm, cm) += Hcc;
    H.block<3, 1>(a, th) += hat;
    H.block<1, 3>(th, a) += hat.transpose();
    H.block<3, 1>(cm, th) += hct;
    H.block<1, 3>(th, cm) += hct.transpose();
  }

  /// out = A X for an A written by dynamics(): uses its structure (p' = v; v' depends on the
  /// attitude only; diagonal roll and pitch; yaw rate from the input), 11 of 81 entries.
  /// Rk4 picks this up instead of a dense product.
  template <class In, class Out>
  static void jacobian_product(const StateJacobian& A, const Eigen::MatrixBase<In>& X, Eigen::MatrixBase<Out>& out) {
    out.template middleRows<3>(kPx) = X.template middleRows<3>(kVx);
    out.template middleRows<3>(kVx).noalias() =
        A.template block<3, 3>(kVx, kRoll).lazyProduct(X.template middleRows<3>(kRoll));
    out.row(kRoll) = A(kRoll, kRoll) * X.row(kRoll);
    out.row(kPitch) = A(kPitch, kPitch) * X.row(kPitch);
    out.row(kYaw).setZero();
  }

 private:
  struct Trig {
    explicit Trig(const State& x) : Trig(x, sin_cos(x[kYaw])) {}
    Trig(const State& x, SinCos yaw) : Trig(sin_cos(x[kRoll]), sin_cos(x[kPitch]), yaw) {}
    Trig(SinCos roll, SinCos pitch, SinCos yaw)
        : cr(roll.cos), sr(roll.sin), cp(pitch.cos), sp(pitch.sin), cy(yaw.cos), sy(yaw.sin) {}
    double cr, sr, cp, sp, cy, sy;
  };

  // RK4's weights (1, 2, 2, 1) and stage j's argument offset: y_j = x + c_j k_{j-1}.
  static constexpr double kRk4Weights[4] = {1.0, 2.0, 2.0, 1.0};
  static constexpr double stage_offset(int j, double h) { return j == 0 ? 0.0 : (j == 3 ? h : 0.5 * h); }

  // rk4_step()'s recursion; on_stage(j, trig, z, alpha, gamma) sees each stage's attitude
  // (its trigonometry and thrust direction) and its argument's attitude sensitivities.
  template <class OnStage>
  void rk4_stages(const State& x, const Input& u, double h, State& x_next, StateJacobian& A, InputJacobian& B,
                  OnStage&& on_stage) const {
    const double t = u[kThrust];
    const double c[4] = {stage_offset(0, h), stage_offset(1, h), stage_offset(2, h), stage_offset(3, h)};
    const auto& w = kRk4Weights;
    // Per angle: rate = d * angle + e * command (d = -1/tau, 0 for yaw; e = k/tau, 1 for yaw).
    const Vector3 d(-1.0 / p_.tau_roll, -1.0 / p_.tau_pitch, 0.0);
    const Vector3 e(p_.k_roll / p_.tau_roll, p_.k_pitch / p_.tau_pitch, 1.0);
    // Stage sensitivities: the angles' d(angle)/d(angle) (alpha) and d(angle)/d(command)
    // (gamma), diagonal; the velocities' on the columns (phi, theta, psi, t, commands) (Yv). The
    // velocity columns of every stage are the identity and all other entries zero.
    Vector3 alpha = Vector3::Ones(), gamma = Vector3::Zero();
    Matrix<3, 7> Yv, Sp, Sv;  // Sp, Sv: sums of w_j K_j, rows p and v
    set_zero(Yv);
    set_zero(Sp);
    set_zero(Sv);
    Vector3 Salpha = Vector3::Zero(), Sgamma = Vector3::Zero();  // ... and of the angles' diagonals
    // Sums start at zero and add w_0 = 1 times the first stage: exactly that stage, as in Rk4.
    State k = State::Zero(), y = x, sum = State::Zero();
    Matrix<3, 7> Kv;  // every entry is set per stage (zeroed for -O1's warnings)
    set_zero(Kv);
    SinCos yaw{};
    for (int j = 0; j < 4; ++j) {
      if (j > 0) y = x + c[j] * k;
      // The yaw rate is the input in every stage, so the two midpoint stages' yaw is the same
      // double, x_psi + (h/2) u_psi: its trigonometry is computed once.
      if (j != 2) yaw = sin_cos(y[kYaw]);
      const Trig s(y, yaw);
      const Vector3 z = thrust_direction(s);
      rates(y, u, z, k);  // k = f(y), as dynamics() computes it
      const Matrix<3, 3> tZa = thrust_direction_jacobian(s, z, t);
      on_stage(j, s, z, alpha, gamma);
      // K_j rows v: t Z_a diag(alpha) | z | t Z_a diag(gamma); rows p: Yv; angles: diagonals.
      Kv.leftCols<3>() = tZa * alpha.asDiagonal();
      Kv.col(3) = z;
      Kv.rightCols<3>() = tZa * gamma.asDiagonal();
      const Vector3 Kalpha = d.cwiseProduct(alpha);
      const Vector3 Kgamma = d.cwiseProduct(gamma) + e;
      sum += w[j] * k;
      Sp += w[j] * Yv;
      Sv += w[j] * Kv;
      Salpha += w[j] * Kalpha;
      Sgamma += w[j] * Kgamma;
      if (j < 3) {  // the next stage's argument sensitivities: Y_{j+1} = [I 0] + c_{j+1} K_j
        Yv = c[j + 1] * Kv;
        alpha = Vector3::Ones() + c[j + 1] * Kalpha;
        gamma = c[j + 1] * Kgamma;
      }
    }
    const double h6 = h / 6.0;
    x_next = x + h6 * sum;
    set_identity(A);
    set_zero(B);
    A.block<3, 3>(kPx, kVx).diagonal().setConstant(h6 * 6.0);  // sum of w_j times the identity
    A.block<3, 3>(kPx, kRoll) = h6 * Sp.leftCols<3>();
    A.block<3, 3>(kVx, kRoll) = h6 * Sv.leftCols<3>();
    A.block<3, 3>(kRoll, kRoll).diagonal() += h6 * Salpha;
    B.block<3, 4>(kPx, kThrust) = h6 * Sp.rightCols<4>();
    B.block<3, 4>(kVx, kThrust) = h6 * Sv.rightCols<4>();
    B.block<3, 3>(kRoll, kRollCmd).diagonal() = h6 * Sgamma;
  }

  // dynamics_curvature() at an attitude (its trigonometry c and thrust direction z) for the
  // velocity rates' weights wv: the Hessian of t wv . z(phi, theta, psi) over (phi, theta, psi, t).
  static void thrust_curvature(const Trig& c, const Vector3& z, double t, const Vector3& wv, Curvature& H) {
    const double wx = wv[0], wy = wv[1], wz = wv[2];
    const double zx = z[0], zy = z[1], zz = z[2];
    // The partials of z in (phi, theta, psi).
    const double zx_r = -c.cy * c.sp * c.sr + c.sy * c.cr, zy_r = -c.sy * c.sp * c.sr - c.cy * c.cr, zz_r = -c.cp * c.sr;
    const double zx_p = c.cy * c.cp * c.cr, zy_p = c.sy * c.cp * c.cr, zz_p = -c.sp * c.cr;
    const double zx_y = -zy, zy_y = zx;  // zz does not depend on psi
    // g and its derivatives: g_a = w . z_a, g_ab = w . z_ab.
    const auto dot = [&](double ax, double ay, double az) { return wx * ax + wy * ay + wz * az; };
    const double g_r = dot(zx_r, zy_r, zz_r), g_p = dot(zx_p, zy_p, zz_p), g_y = dot(zx_y, zy_y, 0.0);
    const double g_rr = -dot(zx, zy, zz);
    const double g_pp = dot(-c.cy * c.sp * c.cr, -c.sy * c.sp * c.cr, -c.cp * c.cr);
    const double g_yy = -dot(zx, zy, 0.0);
    const double g_rp = dot(-c.cy * c.cp * c.sr, -c.sy * c.cp * c.sr, c.sp * c.sr);
    const double g_ry = dot(-zy_r, zx_r, 0.0);
    const double g_py = dot(-zy_p, zx_p, 0.0);
    H << t * g_rr, t * g_rp, t * g_ry, g_r,  //
        t * g_rp, t * g_pp, t * g_py, g_p,   //
        t * g_ry, t * g_py, t * g_yy, g_y,   //
        g_r, g_p, g_y, 0.0;
  }

  // The thrust direction z = R_WB e_z at an attitude, and t dz/d(phi, theta, psi) (A's
  // velocity-attitude block), shared by dynamics() and rk4_step().
  static Vector3 thrust_direction(const Trig& c) {
    return Vector3(c.cy * c.sp * c.cr + c.sy * c.sr, c.sy * c.sp * c.cr - c.cy * c.sr, c.cp * c.cr);
  }
  static Matrix<3, 3> thrust_direction_jacobian(const Trig& c, const Vector3& z, double t) {
    Matrix<3, 3> J;
    J << (-c.cy * c.sp * c.sr + c.sy * c.cr) * t, c.cy * c.cp * c.cr * t, -z[1] * t,  //
        (-c.sy * c.sp * c.sr - c.cy * c.cr) * t, c.sy * c.cp * c.cr * t, z[0] * t,      //
        -c.cp * c.sr * t, -c.sp * c.cr * t, 0.0;
    return J;
  }

  // xdot = f(x, u) with z the thrust direction at x's attitude.
  void rates(const State& x, const Input& u, const Vector3& z, State& xdot) const {
    const double t = u[kThrust];
    xdot.segment<3>(kPx) = x.segment<3>(kVx);
    xdot[kVx] = z[0] * t;
    xdot[kVy] = z[1] * t;
    xdot[kVz] = z[2] * t - p_.gravity;
    xdot[kRoll] = (p_.k_roll * u[kRollCmd] - x[kRoll]) / p_.tau_roll;
    xdot[kPitch] = (p_.k_pitch * u[kPitchCmd] - x[kPitch]) / p_.tau_pitch;
    xdot[kYaw] = u[kYawRateCmd];
  }

  QuadrotorParams p_;
};

}  // namespace sightline
