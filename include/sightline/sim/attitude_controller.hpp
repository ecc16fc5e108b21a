#pragma once
// Low-level attitude controller, the one the NMPC's commands go through on the vehicle:
// (t, roll_cmd, pitch_cmd, yaw_rate_cmd) -> six rotor speed commands. Design and the
// measured closed-loop response: docs/plant.md.

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"
#include "sightline/sim/multirotor_plant.hpp"

namespace sightline {

/// Gains of the attitude controller. Angle and rate gains are angular accelerations
/// (the torque is J times them), so they do not depend on the inertia. The defaults make
/// the closed loop (this controller, rotor lag, rigid body) close to the NMPC's model
/// roll' = (k_roll roll_cmd - roll) / tau_roll with k_roll = 1.1, tau_roll = 0.15 s.
struct AttitudeControllerParams {
  double command_gain = 1.1;    ///< [-] roll/pitch reference = command_gain * command (the NMPC's k_roll, k_pitch)
  double roll_pitch_kp = 200.0;  ///< [1/s^2] angular acceleration per rad of roll/pitch error
  double roll_pitch_kd = 30.0;   ///< [1/s] angular acceleration per rad/s of roll/pitch rate error
  double yaw_rate_kp = 3.0;      ///< [1/s] angular acceleration per rad/s of yaw-rate error

  /// Throws InvalidArgument naming the first bad field and its value.
  void validate() const {
    check::positive("AttitudeControllerParams.command_gain", command_gain);
    check::positive("AttitudeControllerParams.roll_pitch_kp", roll_pitch_kp);
    check::positive("AttitudeControllerParams.roll_pitch_kd", roll_pitch_kd);
    check::positive("AttitudeControllerParams.yaw_rate_kp", yaw_rate_kp);
  }
};

/// Everything one controller evaluation decided.
struct AttitudeControllerOutput {
  RotorSpeeds rotor_speed_commands = RotorSpeeds::Zero();  ///< [rad/s] always finite, in [0, max_rotor_speed]
  double thrust = 0.0;                                     ///< [N] commanded collective thrust, mass * t
  Vector3 torque = Vector3::Zero();                        ///< [N m] commanded body torque, before rotor limits
  bool command_rejected = false;      ///< non-finite command: hover thrust (t = g), level, zero yaw rate used
  bool measurement_rejected = false;  ///< non-finite attitude or rates: trim rotor speeds sent
  bool saturated = false;             ///< some squared rotor speed was clamped to [0, max^2]
};

/// PD on roll and pitch, P on yaw rate, collective thrust mass * t, and a fixed
/// pseudo-inverse allocation to the six rotors. Stateless; compute() never allocates.
class AttitudeController {
 public:
  /// NMPC command u = (t [m/s^2], roll_cmd [rad], pitch_cmd [rad], yaw_rate_cmd [rad/s]).
  using Command = Vector<4>;

  /// `vehicle` is the controller's belief about the vehicle (it may differ from the plant's).
  /// Throws InvalidArgument on invalid parameters or a rotor geometry without full row rank.
  /// Compiled in libsightline (src/sim/attitude_controller.cpp: the LU is instantiated once).
  explicit AttitudeController(const MultirotorParams& vehicle = {}, const AttitudeControllerParams& params = {});

  [[nodiscard]] AttitudeControllerOutput compute(const Command& command, const Eigen::Quaterniond& attitude,
                                                 const Vector3& body_rates) const {
    AttitudeControllerOutput out;
    Command u = command;
    if (!u.allFinite()) {
      u << kGravity, 0.0, 0.0, 0.0;
      out.command_rejected = true;
    }
    out.thrust = vehicle_.mass * u(0);
    if (!attitude.coeffs().allFinite() || !(attitude.norm() > 1e-9) || !body_rates.allFinite()) {
      // Nothing sensible to feed back: hold the trim, let the caller see the flag.
      out.measurement_rejected = true;
      out.rotor_speed_commands.setConstant(vehicle_.hover_rotor_speed());
      return out;
    }

    const Vector3 euler = euler_zyx_from_quaternion(attitude);
    const double sr = std::sin(euler(0)), cr = std::cos(euler(0));
    const double sp = std::sin(euler(1)), cp = std::cos(euler(1));
    // Body rates of the commanded Euler rates (0, 0, yaw_rate_cmd): damping towards them
    // rather than towards zero keeps a banked, yawing vehicle free of angle offsets.
    const double yr = u(3);
    const Vector3 rates_ref(-sp * yr, sr * cp * yr, cr * cp * yr);
    const Vector3 rate_error = rates_ref - body_rates;

    Vector3 alpha;  // desired angular acceleration [rad/s^2]
    alpha.x() = params_.roll_pitch_kp * wrap(params_.command_gain * u(1) - euler(0)) +
                params_.roll_pitch_kd * rate_error.x();
    alpha.y() = params_.roll_pitch_kp * wrap(params_.command_gain * u(2) - euler(1)) +
                params_.roll_pitch_kd * rate_error.y();
    alpha.z() = params_.yaw_rate_kp * rate_error.z();
    // Cancel the gyroscopic term so that each axis sees a double integrator.
    const Vector3 j_omega = vehicle_.inertia.cwiseProduct(body_rates);
    out.torque = vehicle_.inertia.cwiseProduct(alpha) + body_rates.cross(j_omega);

    Vector<4> wrench;
    wrench << out.thrust, out.torque;
    const RotorSpeeds w2 = allocation_pinv_ * wrench;
    const double w2_max = vehicle_.max_rotor_speed * vehicle_.max_rotor_speed;
    for (int i = 0; i < kNumRotors; ++i) {
      const double c = std::clamp(w2(i), 0.0, w2_max);
      out.saturated = out.saturated || c != w2(i);
      out.rotor_speed_commands(i) = std::sqrt(c);
    }
    return out;
  }

  [[nodiscard]] const MultirotorParams& vehicle() const noexcept { return vehicle_; }
  [[nodiscard]] const AttitudeControllerParams& params() const noexcept { return params_; }
  /// Squared rotor speeds -> (F, tau_x, tau_y, tau_z).
  [[nodiscard]] const AllocationMatrix& allocation() const noexcept { return allocation_; }
  /// Its pseudo-inverse, (F, tau) -> squared rotor speeds.
  [[nodiscard]] const Matrix<kNumRotors, 4>& allocation_pinv() const noexcept { return allocation_pinv_; }

 private:
  // Angle error in (-pi, pi].
  static double wrap(double a) { return std::remainder(a, 2.0 * std::numbers::pi); }

  MultirotorParams vehicle_;
  AttitudeControllerParams params_;
  AllocationMatrix allocation_;
  Matrix<kNumRotors, 4> allocation_pinv_;
};

}  // namespace sightline
