// L1MeritLineSearch (solvers/merit_line_search.hpp): the penalty rule, the non-monotone
// acceptance test, and the settings' validation; ConvexificationSettings' validation.
#include <gtest/gtest.h>

#include <limits>
#include <string>

#include "sightline/solvers/convexification.hpp"
#include "sightline/solvers/merit_line_search.hpp"
#include "sightline/solvers/rti_solver.hpp"

namespace sightline {
namespace {

TEST(L1MeritLineSearch, PenaltyExceedsTheMultipliersAndFollowsThemDownAgain) {
  L1MeritLineSearch m;
  m.start();
  m.begin_step(10.0, 1.0, -1.0, 1000.0);
  EXPECT_DOUBLE_EQ(m.penalty(), 1.2 * 1000.0 + 1.0);  // the first step: the need itself
  m.begin_step(10.0, 1.0, -1.0, 2000.0);
  EXPECT_DOUBLE_EQ(m.penalty(), 2401.0);  // up at once
  m.begin_step(10.0, 1.0, -1.0, 10.0);
  EXPECT_DOUBLE_EQ(m.penalty(), 0.5 * (2401.0 + 13.0));  // down halfway to the need
  for (int i = 0; i < 60; ++i) m.begin_step(10.0, 1.0, -1.0, 10.0);
  EXPECT_NEAR(m.penalty(), 13.0, 1e-9);
  EXPECT_GE(m.penalty(), 13.0);
  m.start();
  m.begin_step(10.0, 1.0, -1.0, 0.0);
  EXPECT_DOUBLE_EQ(m.penalty(), 1.0);
}

TEST(L1MeritLineSearch, ArmijoTestAgainstTheCurrentMeritWhenMonotone) {
  LineSearchSettings s;
  s.memory = 1;
  s.armijo = 0.1;
  L1MeritLineSearch m(s);
  m.start();
  m.begin_step(5.0, 0.0, -2.0, 0.0);  // nu = 1, phi0 = 5, D = -2
  EXPECT_DOUBLE_EQ(m.merit(), 5.0);
  EXPECT_DOUBLE_EQ(m.directional_derivative(), -2.0);
  EXPECT_TRUE(m.accepts(4.79, 0.0, 1.0));   // <= 5 - 0.1 * 2
  EXPECT_FALSE(m.accepts(4.81, 0.0, 1.0));
  EXPECT_TRUE(m.accepts(4.89, 0.0, 0.5));   // <= 5 - 0.1 * 0.5 * 2
  EXPECT_FALSE(m.accepts(std::numeric_limits<double>::quiet_NaN(), 0.0, 1.0));
  EXPECT_FALSE(m.accepts(4.0, std::numeric_limits<double>::infinity(), 1.0));
}

TEST(L1MeritLineSearch, NonMonotoneTestLooksBackOverItsMemory) {
  LineSearchSettings s;
  s.armijo = 0.0;
  s.memory = 3;
  L1MeritLineSearch m(s);
  m.start();
  m.begin_step(9.0, 0.0, -1.0, 0.0);
  m.begin_step(4.0, 0.0, -1.0, 0.0);
  m.begin_step(3.0, 0.0, -1.0, 0.0);  // history 9, 4, 3: the reference is 9
  EXPECT_TRUE(m.accepts(8.5, 0.0, 1.0));
  EXPECT_FALSE(m.accepts(9.5, 0.0, 1.0));
  m.begin_step(2.0, 0.0, -1.0, 0.0);  // 9 has left the memory: 4, 3, 2
  EXPECT_FALSE(m.accepts(8.5, 0.0, 1.0));
  EXPECT_TRUE(m.accepts(3.9, 0.0, 1.0));
  // The history is re-weighted with today's penalty: an old infeasible iterate counts more.
  L1MeritLineSearch w(s);
  w.start();
  w.begin_step(1.0, 2.0, -1.0, 0.0);    // nu 1: phi 3
  w.begin_step(1.0, 0.0, -1.0, 10.0);   // nu 13: the first iterate's merit is now 27
  EXPECT_TRUE(w.accepts(26.0, 0.0, 1.0));
  EXPECT_FALSE(w.accepts(28.0, 0.0, 1.0));
}

template <class Settings>
void expect_names(const Settings& s, const std::string& field) {
  try {
    s.validate();
    FAIL() << "accepted a bad " << field;
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(LineSearchSettings, ValidateNamesTheBadField) {
  EXPECT_NO_THROW(LineSearchSettings{}.validate());
  LineSearchSettings s;
  s.memory = 0;
  expect_names(s, "LineSearchSettings.memory");
  s = {};
  s.memory = LineSearchSettings::max_memory + 1;
  expect_names(s, "LineSearchSettings.memory");
  s = {};
  s.penalty_margin = 0.5;
  expect_names(s, "LineSearchSettings.penalty_margin");
  s = {};
  s.armijo = 0.7;
  expect_names(s, "LineSearchSettings.armijo");
  s = {};
  s.backtrack = 1.0;
  expect_names(s, "LineSearchSettings.backtrack");
  s = {};
  s.max_backtracks = -1;
  expect_names(s, "LineSearchSettings.max_backtracks");
  RtiSettings rs;
  rs.line_search.memory = 9;
  expect_names(rs, "RtiSettings.line_search.memory");
}

TEST(ConvexificationSettings, ValidateNamesTheBadField) {
  EXPECT_NO_THROW(ConvexificationSettings{}.validate());
  ConvexificationSettings c;
  c.method = static_cast<Convexification>(5);
  expect_names(c, "ConvexificationSettings.method");
  c = {};
  c.pivot_floor = 1.0;
  expect_names(c, "ConvexificationSettings.pivot_floor");
  c = {};
  c.bound_shift = 0.0;
  expect_names(c, "ConvexificationSettings.bound_shift");
  c = {};
  c.row_weight = -1.0;
  expect_names(c, "ConvexificationSettings.row_weight");
  RtiSettings rs;
  rs.convexification.bound_shift = std::numeric_limits<double>::quiet_NaN();
  expect_names(rs, "RtiSettings.convexification.bound_shift");
  EXPECT_EQ(to_string(Convexification::active_set), "active_set");
  EXPECT_EQ(to_string(Convexification::gauss_newton), "gauss_newton");
}

}  // namespace
}  // namespace sightline
