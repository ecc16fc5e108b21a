// sin_cos() against libm: within two ulps wherever it reduces the argument itself, libm's own
// values beyond that, and libm's NaNs.

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "sightline/core/trig.hpp"

namespace sightline {
namespace {

// |a - ref| in units in the last place of ref.
double ulps(double a, double ref) {
  const double r = std::fabs(ref);
  return std::fabs(a - ref) / (std::nextafter(r, std::numeric_limits<double>::infinity()) - r);
}

void expect_within_two_ulps(double x) {
  const SinCos sc = sin_cos(x);
  EXPECT_LE(ulps(sc.sin, std::sin(x)), 2.0) << "sin at x = " << x;
  EXPECT_LE(ulps(sc.cos, std::cos(x)), 2.0) << "cos at x = " << x;
}

TEST(SinCos, AgreesWithLibmToTwoUlpsOverEveryQuadrant) {
  std::mt19937_64 rng(7);
  // Attitude angles, a few turns, and up to the reduction's limit.
  for (const double range : {0.8, 4.0, 100.0, kSinCosReducedLimit}) {
    std::uniform_real_distribution<double> angle(-range, range);
    for (int i = 0; i < 20000; ++i) expect_within_two_ulps(angle(rng));
  }
}

TEST(SinCos, AgreesWithLibmNextToMultiplesOfHalfPi) {
  // Where x - q pi/2 cancels most of x's bits: the reduction's lower parts must carry them.
  for (int q = -60000; q <= 60000; q += 7) {
    double x = q * 1.57079632679489661923;
    for (int step = 0; step < 3; ++step) {
      expect_within_two_ulps(x);
      expect_within_two_ulps(-x);
      x = std::nextafter(x, std::numeric_limits<double>::infinity());
    }
  }
}

TEST(SinCos, ExactValuesAndTinyArguments) {
  EXPECT_EQ(sin_cos(0.0).sin, 0.0);
  EXPECT_EQ(sin_cos(0.0).cos, 1.0);
  for (const double x : {1e-300, std::numeric_limits<double>::denorm_min(), -1e-200}) {
    EXPECT_EQ(sin_cos(x).sin, x);
    EXPECT_EQ(sin_cos(x).cos, 1.0);
  }
}

TEST(SinCos, BeyondTheLimitAndNonFiniteGoToLibm) {
  for (const double x : {std::nextafter(kSinCosReducedLimit, 2.0 * kSinCosReducedLimit), -3.0e5, 1.0e300}) {
    EXPECT_EQ(sin_cos(x).sin, std::sin(x)) << x;
    EXPECT_EQ(sin_cos(x).cos, std::cos(x)) << x;
  }
  for (const double x : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                         -std::numeric_limits<double>::infinity()}) {
    EXPECT_TRUE(std::isnan(sin_cos(x).sin)) << x;
    EXPECT_TRUE(std::isnan(sin_cos(x).cos)) << x;
  }
}

}  // namespace
}  // namespace sightline
