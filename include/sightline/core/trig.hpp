#pragma once
// sin and cos of one angle in one pass, for the model's and the camera's attitude (over a
// hundred calls per RTI step). libm's sincos handles every double, through branches on the
// argument's size; angles here are small, for which a three-part Cody-Waite reduction by pi/2 is exact
// enough and fdlibm's __kernel_sin and __kernel_cos polynomials (errors below 2^-58 on
// [-pi/4, pi/4]) finish, in fewer instructions than glibc's (docs/performance-log.md, step 27).
// The result is libm's to within two ulps (tests/core/test_trig.cpp); arguments beyond
// kSinCosReducedLimit, and NaN and infinities, go to libm.

#include <cmath>
#include <cstdint>

namespace sightline {

struct SinCos {
  double sin;
  double cos;
};

/// The largest |x| that sin_cos() reduces itself: q (pi/2)'s leading parts are then exact
/// products (q below 2^20, the parts 33 bits wide).
inline constexpr double kSinCosReducedLimit = 1.0e5;

/// sin x and cos x (see the file's comment for the accuracy).
[[nodiscard]] inline SinCos sin_cos(double x) noexcept {
  if (!(std::fabs(x) <= kSinCosReducedLimit)) return {std::sin(x), std::cos(x)};  // NaN too
  // pi/2 in three parts (fdlibm's e_rem_pio2.c): the first two 33 bits wide, so q times them
  // is exact, and their differences from x cancel exactly.
  constexpr double kTwoOverPi = 6.36619772367581382433e-01;
  constexpr double kPio2Hi = 1.57079632673412561417e+00;
  constexpr double kPio2Mid = 6.07710050630396597660e-11;
  constexpr double kPio2Lo = 2.02226624879595063154e-21;
  constexpr double kRoundToInt = 6755399441055744.0;  // 1.5 * 2^52: adding it rounds to an integer
  const double q = (x * kTwoOverPi + kRoundToInt) - kRoundToInt;
  const double r = ((x - q * kPio2Hi) - q * kPio2Mid) - q * kPio2Lo;  // |r| <= pi/4 (and a little)
  const double z = r * r, w = z * z;
  // __kernel_sin(r, 0, 0)
  constexpr double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
                   S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
                   S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
  const double sr = r + z * r * (S1 + z * (S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)));
  // __kernel_cos(r, 0): 1 - z/2 + z^2 C(z), with 1 - z/2's rounding error added back.
  constexpr double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
                   C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
                   C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
  const double p = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
  const double hz = 0.5 * z, one_minus_hz = 1.0 - hz;
  const double cr = one_minus_hz + (((1.0 - one_minus_hz) - hz) + z * p);
  // x = q pi/2 + r: rotate (sin r, cos r) by q quarter turns.
  const auto n = static_cast<std::int32_t>(q);
  const double s = (n & 1) ? cr : sr, c = (n & 1) ? sr : cr;
  return {(n & 2) ? -s : s, ((n + 1) & 2) ? -c : c};
}

}  // namespace sightline
