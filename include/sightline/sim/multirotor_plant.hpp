#pragma once
// The closed-loop simulation plant: a rigid-body hexarotor (RotorS "firefly") with
// first-order rotor-speed lag. The NMPC's model is NOT this plant; the gap between the
// two is what the closed-loop results measure. Physics and conventions: docs/plant.md.

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <fmt/format.h>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"

namespace sightline {

/// Number of rotors of the plant (hexarotor).
inline constexpr int kNumRotors = 6;
/// Rotor speeds [rad/s], indexed as in MultirotorParams.
using RotorSpeeds = Vector<kNumRotors>;
/// Maps squared rotor speeds [(rad/s)^2] to (collective thrust [N], body torque x, y, z [N m]).
using AllocationMatrix = Matrix<4, kNumRotors>;

/// Vehicle parameters; every default is the RotorS firefly value (PARAMETERS.md).
/// Rotor i sits at azimuth rotor0_angle + i * 60 deg from body x (counter-clockwise
/// seen from above, body z up) at distance arm_length; even-indexed rotors spin
/// counter-clockwise seen from above, odd ones clockwise (RotorS firefly: rotor 0 is
/// "front left" at +30 deg, ccw).
struct MultirotorParams {
  double mass = 1.5435;  ///< [kg] firefly 1.5 kg plus the reference's sensor (the NMPC's mass)
  Vector3 inertia = Vector3(0.0347563, 0.0458929, 0.0977);  ///< [kg m^2] principal moments about body x, y, z
  double arm_length = 0.215;                             ///< [m] rotor hub to centre of mass
  double rotor0_angle = std::numbers::pi / 6.0;          ///< [rad] azimuth of rotor 0 from body x
  double thrust_constant = 8.54858e-6;                   ///< [N/(rad/s)^2] rotor thrust = k_f w^2
  double moment_constant = 0.016;                        ///< [m] rotor drag moment = k_m * thrust
  double max_rotor_speed = 838.0;                        ///< [rad/s] command and state upper limit
  double motor_time_constant_up = 0.0125;                ///< [s] rotor-speed lag when speeding up
  double motor_time_constant_down = 0.025;               ///< [s] rotor-speed lag when slowing down

  /// Throws InvalidArgument naming the first bad field and its value.
  void validate() const {
    check::positive("MultirotorParams.mass", mass);
    check::positive("MultirotorParams.inertia", inertia);
    check::positive("MultirotorParams.arm_length", arm_length);
    check::finite("MultirotorParams.rotor0_angle", rotor0_angle);
    check::positive("MultirotorParams.thrust_constant", thrust_constant);
    check::positive("MultirotorParams.moment_constant", moment_constant);
    check::positive("MultirotorParams.max_rotor_speed", max_rotor_speed);
    check::positive("MultirotorParams.motor_time_constant_up", motor_time_constant_up);
    check::positive("MultirotorParams.motor_time_constant_down", motor_time_constant_down);
    if (!(hover_rotor_speed() < max_rotor_speed))
      throw InvalidArgument("MultirotorParams.max_rotor_speed", fmt::format("{}", max_rotor_speed),
                            fmt::format("must exceed the hover rotor speed {} (vehicle cannot hover)",
                                        hover_rotor_speed()));
  }

  /// Position of rotor i's hub in the body frame [m].
  [[nodiscard]] Vector3 rotor_position(int i) const {
    const double a = rotor0_angle + i * (std::numbers::pi / 3.0);
    return Vector3(arm_length * std::cos(a), arm_length * std::sin(a), 0.0);
  }
  /// +1 if rotor i spins counter-clockwise seen from above (its drag torque on the body
  /// is then clockwise, -z), -1 if clockwise.
  [[nodiscard]] static constexpr double rotor_spin(int i) { return i % 2 == 0 ? 1.0 : -1.0; }

  /// The wrench of squared rotor speeds: (F, tau_x, tau_y, tau_z) = A w^2.
  [[nodiscard]] AllocationMatrix allocation_matrix() const {
    AllocationMatrix a;
    for (int i = 0; i < kNumRotors; ++i) {
      const Vector3 r = rotor_position(i);
      // r x (0, 0, f) = (r_y f, -r_x f, 0); the drag reaction opposes the spin.
      a(0, i) = thrust_constant;
      a(1, i) = thrust_constant * r.y();
      a(2, i) = -thrust_constant * r.x();
      a(3, i) = -rotor_spin(i) * moment_constant * thrust_constant;
    }
    return a;
  }

  /// Rotor speed at which all six rotors together carry the weight [rad/s].
  [[nodiscard]] double hover_rotor_speed() const {
    return std::sqrt(mass * kGravity / (kNumRotors * thrust_constant));
  }
  /// Collective thrust with every rotor at max_rotor_speed [N].
  [[nodiscard]] double max_thrust() const {
    return kNumRotors * thrust_constant * max_rotor_speed * max_rotor_speed;
  }
};

/// The plant's full state.
struct MultirotorState {
  Vector3 position = Vector3::Zero();                            ///< [m] world frame, z up
  Vector3 velocity = Vector3::Zero();                            ///< [m/s] world frame
  Eigen::Quaterniond attitude = Eigen::Quaterniond::Identity();  ///< R_WB (body to world), unit
  Vector3 body_rates = Vector3::Zero();                          ///< [rad/s] angular velocity, body frame
  RotorSpeeds rotor_speeds = RotorSpeeds::Zero();                ///< [rad/s] actual (lagged) rotor speeds
};

/// Quaternion of R_WB = Rz(yaw) Ry(pitch) Rx(roll) [rad].
[[nodiscard]] inline Eigen::Quaterniond quaternion_from_euler_zyx(double roll, double pitch, double yaw) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Vector3::UnitZ()) *
                            Eigen::AngleAxisd(pitch, Vector3::UnitY()) *
                            Eigen::AngleAxisd(roll, Vector3::UnitX()));
}

/// (roll, pitch, yaw) [rad] of R_WB = Rz(yaw) Ry(pitch) Rx(roll); pitch in [-pi/2, pi/2],
/// roll and yaw in (-pi, pi].
[[nodiscard]] inline Vector3 euler_zyx_from_quaternion(const Eigen::Quaterniond& q) {
  const Matrix3 r = q.normalized().toRotationMatrix();
  return Vector3(std::atan2(r(2, 1), r(2, 2)), std::asin(std::clamp(-r(2, 0), -1.0, 1.0)),
                 std::atan2(r(1, 0), r(0, 0)));
}

/// Rigid-body hexarotor with first-order rotor lag, integrated with classic RK4.
///
/// Model / data split: the parameters are fixed at construction; step() works on
/// fixed-size members only and never allocates. Ground contact is not modelled: the
/// vehicle may sink below z = 0, which below_ground() reports.
class MultirotorPlant {
 public:
  /// `substep_dt` [s] is the RK4 step; step(dt) splits dt into equal substeps no longer than it.
  explicit MultirotorPlant(const MultirotorParams& params = {}, double substep_dt = 1e-3)
      : params_(params), substep_dt_(substep_dt) {
    params_.validate();
    check::positive("MultirotorPlant.substep_dt", substep_dt_);
    allocation_ = params_.allocation_matrix();
    inertia_inv_ = params_.inertia.cwiseInverse();
    reset(hover_state(Vector3::Zero()));
  }

  /// Level, at rest, rotors at the hover speed: an equilibrium of the plant.
  [[nodiscard]] MultirotorState hover_state(const Vector3& position, double yaw = 0.0) const {
    MultirotorState s;
    s.position = position;
    s.attitude = quaternion_from_euler_zyx(0.0, 0.0, yaw);
    s.rotor_speeds.setConstant(params_.hover_rotor_speed());
    return s;
  }

  /// Replace the state and zero the clock. Throws InvalidArgument on a non-finite entry,
  /// a zero quaternion or a rotor speed outside [0, max_rotor_speed]; normalises the quaternion.
  void reset(const MultirotorState& state) {
    check::finite("MultirotorState.position", state.position);
    check::finite("MultirotorState.velocity", state.velocity);
    check::finite("MultirotorState.attitude", state.attitude.coeffs());
    check::finite("MultirotorState.body_rates", state.body_rates);
    check::non_negative("MultirotorState.rotor_speeds", state.rotor_speeds);
    if (!(state.attitude.norm() > 1e-9))
      throw InvalidArgument("MultirotorState.attitude", "(zero quaternion)", "must be non-zero");
    for (int i = 0; i < kNumRotors; ++i)
      if (state.rotor_speeds(i) > params_.max_rotor_speed)
        throw InvalidArgument(fmt::format("MultirotorState.rotor_speeds[{}]", i),
                              fmt::format("{}", state.rotor_speeds(i)),
                              fmt::format("must be <= max_rotor_speed {}", params_.max_rotor_speed));
    state_ = state;
    state_.attitude.normalize();
    x_ = pack(state_);
    time_ = 0.0;
    const Vector<4> wrench = allocation_ * state_.rotor_speeds.cwiseAbs2();
    thrust_ = wrench(0);
    torque_ = wrench.tail<3>();
  }

  /// Advance by dt [s] holding the rotor speed commands [rad/s], clamped to
  /// [0, max_rotor_speed]. Throws InvalidArgument on a non-positive dt or a non-finite
  /// command: the plant never guesses what a broken controller meant.
  void step(const RotorSpeeds& rotor_speed_commands, double dt) {
    check::positive("MultirotorPlant.step.dt", dt);
    RotorSpeeds cmd;
    for (int i = 0; i < kNumRotors; ++i) {
      if (!std::isfinite(rotor_speed_commands(i)))
        throw InvalidArgument(fmt::format("MultirotorPlant.step.rotor_speed_commands[{}]", i),
                              fmt::format("{}", rotor_speed_commands(i)), "must be finite");
      cmd(i) = std::clamp(rotor_speed_commands(i), 0.0, params_.max_rotor_speed);
    }
    const int n = std::max(1, static_cast<int>(std::ceil(dt / substep_dt_ - 1e-9)));
    const double h = dt / n;
    double thrust_impulse = 0.0;
    Vector3 torque_impulse = Vector3::Zero();
    for (int k = 0; k < n; ++k) {
      // The lag is monotone towards the command, so the up/down choice at the start of
      // the substep holds for all of it.
      RotorSpeeds inv_tau;
      for (int i = 0; i < kNumRotors; ++i)
        inv_tau(i) = 1.0 / (cmd(i) > x_(kW + i) ? params_.motor_time_constant_up
                                                 : params_.motor_time_constant_down);
      Wrench w1, w2, w3, w4;
      const StateVector k1 = derivative(x_, cmd, inv_tau, w1);
      const StateVector k2 = derivative(x_ + 0.5 * h * k1, cmd, inv_tau, w2);
      const StateVector k3 = derivative(x_ + 0.5 * h * k2, cmd, inv_tau, w3);
      const StateVector k4 = derivative(x_ + h * k3, cmd, inv_tau, w4);
      x_ += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      x_.segment<4>(kQ).normalize();
      // Rotor speeds cannot leave [0, max]: the lag only moves them towards a clamped command.
      x_.segment<kNumRotors>(kW) = x_.segment<kNumRotors>(kW).cwiseMax(0.0).cwiseMin(params_.max_rotor_speed);
      // Same quadrature as the state: the impulse over the substep.
      const Vector<4> wrench_avg = (w1 + 2.0 * w2 + 2.0 * w3 + w4) / 6.0;
      thrust_impulse += h * wrench_avg(0);
      torque_impulse += h * wrench_avg.tail<3>();
    }
    time_ += dt;
    thrust_ = thrust_impulse / dt;
    torque_ = torque_impulse / dt;
    unpack();
  }

  [[nodiscard]] const MultirotorParams& params() const noexcept { return params_; }
  [[nodiscard]] double substep_dt() const noexcept { return substep_dt_; }
  /// Simulated time since the last reset [s].
  [[nodiscard]] double time() const noexcept { return time_; }
  [[nodiscard]] const MultirotorState& state() const noexcept { return state_; }
  [[nodiscard]] const Vector3& position() const noexcept { return state_.position; }
  [[nodiscard]] const Vector3& velocity() const noexcept { return state_.velocity; }
  [[nodiscard]] const Eigen::Quaterniond& attitude() const noexcept { return state_.attitude; }
  /// R_WB [-].
  [[nodiscard]] Matrix3 rotation() const { return state_.attitude.toRotationMatrix(); }
  /// (roll, pitch, yaw) [rad], the NMPC's attitude states.
  [[nodiscard]] Vector3 euler_zyx() const { return euler_zyx_from_quaternion(state_.attitude); }
  [[nodiscard]] const Vector3& body_rates() const noexcept { return state_.body_rates; }
  [[nodiscard]] const RotorSpeeds& rotor_speeds() const noexcept { return state_.rotor_speeds; }
  /// Rotor torque on the body (thrust arms plus drag moments) [N m], averaged over the
  /// last step(); after reset(), the value at the reset rotor speeds.
  [[nodiscard]] const Vector3& body_torque() const noexcept { return torque_; }
  /// Collective rotor thrust along body z [N], averaged like body_torque().
  [[nodiscard]] double thrust() const noexcept { return thrust_; }
  /// True when the centre of mass is below the given ground height [m]; nothing else happens.
  [[nodiscard]] bool below_ground(double ground_height = 0.0) const noexcept {
    return state_.position.z() < ground_height;
  }

 private:
  // Packed state: p, v, q (x, y, z, w: Eigen's coeffs order), omega, rotor speeds.
  static constexpr int kP = 0, kV = 3, kQ = 6, kOmega = 10, kW = 13, kNx = 13 + kNumRotors;
  using StateVector = Vector<kNx>;
  using Wrench = Vector<4>;

  static StateVector pack(const MultirotorState& s) {
    StateVector x;
    x << s.position, s.velocity, s.attitude.coeffs(), s.body_rates, s.rotor_speeds;
    return x;
  }
  void unpack() {
    state_.position = x_.segment<3>(kP);
    state_.velocity = x_.segment<3>(kV);
    state_.attitude.coeffs() = x_.segment<4>(kQ);
    state_.body_rates = x_.segment<3>(kOmega);
    state_.rotor_speeds = x_.segment<kNumRotors>(kW);
  }

  // Time derivative of the packed state; `wrench` receives the rotor thrust and torque.
  StateVector derivative(const StateVector& x, const RotorSpeeds& cmd, const RotorSpeeds& inv_tau,
                         Wrench& wrench) const {
    const Eigen::Quaterniond q(Vector<4>(x.segment<4>(kQ)));  // (x, y, z, w) coefficients
    const Vector3 omega = x.segment<3>(kOmega);
    const RotorSpeeds w = x.segment<kNumRotors>(kW);
    // Intermediate RK4 stages leave the unit sphere slightly; rotate with the unit quaternion.
    const Matrix3 r = q.normalized().toRotationMatrix();
    wrench = allocation_ * w.cwiseAbs2();
    const Vector3 torque = wrench.tail<3>();
    const Vector3 j_omega = params_.inertia.cwiseProduct(omega);

    StateVector dx;
    dx.segment<3>(kP) = x.segment<3>(kV);
    dx.segment<3>(kV) = r.col(2) * (wrench(0) / params_.mass) - Vector3(0.0, 0.0, kGravity);
    // q' = 1/2 q (x) (0, omega)
    const Eigen::Quaterniond q_dot = q * Eigen::Quaterniond(0.0, omega.x(), omega.y(), omega.z());
    dx.segment<4>(kQ) = 0.5 * q_dot.coeffs();
    dx.segment<3>(kOmega) = inertia_inv_.cwiseProduct(torque - omega.cross(j_omega));
    dx.segment<kNumRotors>(kW) = (cmd - w).cwiseProduct(inv_tau);
    return dx;
  }

  MultirotorParams params_;
  double substep_dt_;
  AllocationMatrix allocation_;
  Vector3 inertia_inv_;
  StateVector x_;
  MultirotorState state_;
  double time_ = 0.0;
  double thrust_ = 0.0;
  Vector3 torque_ = Vector3::Zero();
};

}  // namespace sightline
