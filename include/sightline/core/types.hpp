#pragma once
// Library-wide scalar, vector aliases and compile-time capacities.

#include <Eigen/Core>

/// Inline every call in the marked function, recursively (GCC, Clang). For the few small hot
/// kernels whose fixed-size Eigen products must be inlined whatever the translation unit's
/// inlining budget: without it GCC 12 called Eigen's per-coefficient assignment once per
/// coefficient of a 9x9 product in the unit that compiles the paper's solver.
/// Off in sanitizer builds (SIGHTLINE_SANITIZED, cmake/SightlineSanitize.cmake): there speed does
/// not matter, and the instrumented, flattened dynamic-block products grew to a few hundred kB
/// of code per instantiation, which dominated those builds' compile time.
#if defined(__GNUC__) && !defined(SIGHTLINE_SANITIZED)
#define SIGHTLINE_FLATTEN [[gnu::flatten]]
#else
#define SIGHTLINE_FLATTEN
#endif

namespace sightline {

using Scalar = double;
using Vector2 = Eigen::Matrix<double, 2, 1>;
using Vector3 = Eigen::Matrix<double, 3, 1>;
using Matrix3 = Eigen::Matrix<double, 3, 3>;

template <int N>
using Vector = Eigen::Matrix<double, N, 1>;
template <int R, int C>
using Matrix = Eigen::Matrix<double, R, C>;

/// Infinity for bounds; any bound at or beyond +-kInf is treated as absent (Ipopt's convention).
inline constexpr double kInf = 1e20;

/// Compile-time capacity of obstacles per problem; the active count is chosen at run time.
inline constexpr int kMaxObstacles = 8;

/// Gravitational acceleration [m/s^2], as in the reference implementation.
inline constexpr double kGravity = 9.8066;

/// m = 0 by plain vector stores, for the per-step code. Eigen 3.4's setZero(), setIdentity()
/// and assignments of Zero() to a plain matrix call std::fill_n, which GCC 12 compiles to
/// `rep stosq` from 12 doubles on: a microcoded instruction, dearer than the stores it replaces
/// (docs/performance-log.md, step 34). Assigning through array() takes Eigen's own vectorised
/// loop.
template <class Derived>
void set_zero(Eigen::MatrixBase<Derived>& m) {
  m.array() = 0.0;
}
/// m = I, by set_zero() and the diagonal.
template <class Derived>
void set_identity(Eigen::MatrixBase<Derived>& m) {
  set_zero(m);
  m.diagonal().setOnes();
}

}  // namespace sightline
