#pragma once
// Library-wide scalar, vector aliases and compile-time capacities.

#include <Eigen/Core>

namespace sightline {

using Scalar = double;
using Vector2 = Eigen::Matrix<double, 2, 1>;
using Vector3 = Eigen::Matrix<double, 3, 1>;
using Matrix3 = Eigen::Matrix<double, 3, 3>;

template <int N>
using Vector = Eigen::Matrix<double, N, 1>;
template <int R, int C>
using Matrix = Eigen::Matrix<double, R, C>;

/// Compile-time capacity of obstacles per problem; the active count is chosen at run time.
inline constexpr int kMaxObstacles = 8;

/// Gravitational acceleration [m/s^2], as in the reference implementation.
inline constexpr double kGravity = 9.8066;

}  // namespace sightline
