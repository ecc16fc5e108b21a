// The failure policy's stages on their own (solvers/failure_policy.hpp): the last good plan
// played on at its age, then nothing (hover); the NLP stage off unless built on.
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "sightline/ocp/paper_problem.hpp"
#include "sightline/solvers/failure_policy.hpp"

namespace {

using sightline::PlanFallback;
using V = sightline::Vector<2>;

TEST(PlanFallback, PlaysTheLastPlanOnAtItsAgeThenAnswersNothing) {
  PlanFallback<2> p(3, 0.2);  // inputs 0.2 s apart
  EXPECT_FALSE(p.input().has_value());  // no plan yet
  p.record([](int k) { return V(k, 10.0 * k); });
  ASSERT_TRUE(p.valid());
  EXPECT_EQ(*p.input(), V(0, 0));
  p.age_by(0.1);  // half-way to node 1
  EXPECT_NEAR((*p.input() - V(0.5, 5.0)).norm(), 0.0, 1e-12);
  p.age_by(0.35);  // 0.45 s: past the last node's start, held
  EXPECT_EQ(*p.input(), V(2, 20));
  p.age_by(0.2);  // 0.65 s: used up
  EXPECT_FALSE(p.input().has_value());
  p.record([](int k) { return V(k, 0.0); });  // a new plan restarts the clock
  EXPECT_EQ(*p.input(), V(0, 0));
  p.forget();
  EXPECT_FALSE(p.input().has_value());
}

TEST(PlanFallback, NonFinitePlanIsNoPlan) {
  PlanFallback<2> p(2, 0.1);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  p.record([&](int) { return V(nan, 0.0); });
  EXPECT_FALSE(p.valid());
  EXPECT_FALSE(p.input().has_value());
  PlanFallback<2> q(3, 0.1);
  q.record([&](int k) { return k < 2 ? V(1, 1) : V(nan, 0.0); });  // finite at first, not later
  q.age_by(0.05);
  EXPECT_EQ(*q.input(), V(1, 1));
  q.age_by(0.1);  // between nodes 1 and 2: the interpolation reads the NaN
  EXPECT_FALSE(q.input().has_value());
}

TEST(NlpFallback, OffUnlessBuiltOn) {
  using sightline::PaperOcp;
  const PaperOcp ocp = sightline::make_paper_ocp();
  sightline::NlpFallback<PaperOcp> off;
  EXPECT_FALSE(off.enabled());
  std::vector<PaperOcp::State> x(11, PaperOcp::State::Zero()), xs = x;
  std::vector<PaperOcp::Input> u(10, ocp.hover()), us = u;
  PaperOcp::Slacks sl = PaperOcp::Slacks::Zero();
  EXPECT_FALSE(off.solve(ocp, x[0], x, u, sl, xs, us, 0.0, 0.0, std::chrono::steady_clock::now()));
  EXPECT_EQ(off.solves(), 0);
#if SIGHTLINE_HAS_IPOPT
  sightline::NlpFallback<PaperOcp> on(ocp, 0.5);
  EXPECT_TRUE(on.enabled());
  EXPECT_GT(on.need_us(), 0.0);  // calibrated at construction
  PaperOcp::State x0 = PaperOcp::State::Zero();
  x0[0] = 0.5;  // half a metre from the hover reference at the origin
  ASSERT_TRUE(on.solve(ocp, x0, x, u, sl, xs, us, 0.0, 0.0, std::chrono::steady_clock::now()));
  EXPECT_EQ(on.solves(), 1);
  EXPECT_EQ(x[0], x0);  // the NLP's initial-state constraint
  EXPECT_EQ(x.size(), 11u);
  EXPECT_EQ(xs.size(), 11u);  // the scratch keeps its size
  // A budget smaller than what a fallback needs: it does not run.
  EXPECT_FALSE(on.solve(ocp, x0, x, u, sl, xs, us, 1.0, 0.0, std::chrono::steady_clock::now()));
  EXPECT_EQ(on.solves(), 1);
#endif
}

}  // namespace
