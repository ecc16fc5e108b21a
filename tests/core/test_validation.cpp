// Every configuration-time rule not already exercised by tests/models and tests/costs: each bad
// input throws sightline::InvalidArgument whose message names the field and the offending value
// ("<field> = <value>: <rule>"), and a rejected change leaves the object as it was.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <string_view>

#include <Eigen/Eigenvalues>
#include <fmt/format.h>

#include "sightline/core/camera.hpp"
#include "sightline/core/environment.hpp"
#include "sightline/costs/action_cost.hpp"
#include "sightline/costs/avoidance_cost.hpp"
#include "sightline/costs/navigation_cost.hpp"
#include "sightline/costs/perception_cost.hpp"

namespace sightline {
namespace {

using M = QuadrotorModel;
const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

/// f() must throw InvalidArgument with field() == field and "field = value" in what(), plus
/// `also` (e.g. the rule, or a value the rule quotes) when given.
template <class F>
::testing::AssertionResult rejects(F&& f, std::string_view field, std::string_view value, std::string_view also = {}) {
  try {
    f();
  } catch (const InvalidArgument& e) {
    const std::string what = e.what();
    const std::string expected = fmt::format("{} = {}", field, value);
    if (e.field() != field)
      return ::testing::AssertionFailure() << "field() is \"" << e.field() << "\", expected \"" << field << "\"";
    if (what.find(expected) == std::string::npos)
      return ::testing::AssertionFailure() << "what() \"" << what << "\" lacks \"" << expected << "\"";
    if (!also.empty() && what.find(also) == std::string::npos)
      return ::testing::AssertionFailure() << "what() \"" << what << "\" lacks \"" << also << "\"";
    return ::testing::AssertionSuccess() << what;
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "threw something other than InvalidArgument: " << e.what();
  }
  return ::testing::AssertionFailure() << "accepted; expected InvalidArgument on " << field;
}

// ---------------------------------------------------------------- CameraParams
TEST(CameraParamsValidation, DefaultsAreValid) { EXPECT_NO_THROW(CameraParams{}.validate()); }

TEST(CameraParamsValidation, RejectsNonFiniteValues) {
  CameraParams c;
  c.cx = kInf;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.cx", "inf", "must be finite"));
  c = {};
  c.cy = kNaN;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.cy", "nan", "must be finite"));
  c = {};
  c.fx = kNaN;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.fx", "nan", "must be finite"));
  c = {};
  c.p_BC.z() = -kInf;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.p_BC[2]", "-inf", "must be finite"));
  c = {};
  c.R_BC(1, 2) = kNaN;  // column-major: linear index 7
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.R_BC[7]", "nan", "must be finite"));
}

TEST(CameraParamsValidation, RejectsNonPositiveFocalLengthX) {
  CameraParams c;
  c.fx = 0.0;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.fx", "0", "must be > 0"));
  c.fx = -448.1;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.fx", "-448.1", "must be > 0"));
}

TEST(CameraParamsValidation, RejectsNonPositiveFocalLengthY) {
  CameraParams c;
  c.fy = -1.5;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.fy", "-1.5", "must be > 0"));
}

TEST(CameraParamsValidation, RejectsNonPositiveColumns) {
  CameraParams c;
  c.cols = 0.0;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.cols", "0", "must be > 0"));
}

TEST(CameraParamsValidation, RejectsNonPositiveRows) {
  CameraParams c;
  c.rows = -480.0;
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.rows", "-480", "must be > 0"));
}

TEST(CameraParamsValidation, RejectsAReflection) {
  CameraParams c;
  c.R_BC.col(0) *= -1.0;  // orthogonal, determinant -1
  // The orthogonality error is 0 or a rounding error (8.9e-18 with FMA contractions: native).
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.R_BC", "(orthogonality error ",
                      ", determinant -1): must be a rotation matrix"));
}

TEST(CameraParamsValidation, RejectsANonOrthogonalMatrix) {
  CameraParams c;
  c.R_BC *= 2.0;  // R'R = 4 I: orthogonality error 3, determinant 8
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.R_BC", "(orthogonality error 3, determinant 8)",
                      "must be a rotation matrix"));
  c = {};
  c.R_BC(0, 1) += 1e-6;  // slightly sheared: far above the 1e-9 tolerance
  const double ortho = (c.R_BC.transpose() * c.R_BC - Matrix3::Identity()).cwiseAbs().maxCoeff();
  ASSERT_GT(ortho, 1e-7);
  EXPECT_TRUE(rejects([&] { c.validate(); }, "CameraParams.R_BC", fmt::format("(orthogonality error {:.3g}, ", ortho)));
}

TEST(CameraParamsValidation, PerceptionCostValidatesItsCamera) {
  PerceptionParams p;
  p.camera.rows = 0.0;
  EXPECT_TRUE(rejects([&] { PerceptionCost term(p); }, "CameraParams.rows", "0"));
}

// ---------------------------------------------------------------- PerceptionParams
TEST(PerceptionParamsValidation, RejectsNegativeH) {
  PerceptionParams p;
  p.h = -7.49;
  EXPECT_TRUE(rejects([&] { PerceptionCost term(p); }, "PerceptionCost.h", "-7.49", "must be >= 0"));
  p = {};
  p.h = kNaN;
  EXPECT_TRUE(rejects([&] { PerceptionCost term(p); }, "PerceptionCost.h", "nan", "must be finite"));
}

TEST(PerceptionParamsValidation, RejectsNegativeTerminalH) {
  PerceptionParams p;
  p.h_terminal = -0.3745;
  EXPECT_TRUE(rejects([&] { PerceptionCost term(p); }, "PerceptionCost.h_terminal", "-0.3745", "must be >= 0"));
}

TEST(PerceptionParamsValidation, RejectsExtensionAngleOutOfRange) {
  for (double bad : {0.0, -0.2, 1.5, 1.6, kNaN}) {
    PerceptionParams p;
    p.extension_angle = bad;
    EXPECT_TRUE(rejects([&] { PerceptionCost term(p); }, "PerceptionCost.extension_angle", fmt::format("{}", bad),
                        "must lie in (0, 1.5) rad"));
  }
  PerceptionParams p;
  p.extension_angle = 1.49;  // just inside
  EXPECT_NO_THROW(PerceptionCost{p});
}

TEST(PerceptionParamsValidation, RejectedParamsLeaveTheTermUnchanged) {
  PerceptionCost term;
  PerceptionParams p;
  p.h = -1.0;
  EXPECT_THROW(term.set_params(p), InvalidArgument);
  EXPECT_EQ(term.params().h, PerceptionParams{}.h);
}

// ---------------------------------------------------------------- Obstacle via ObstacleSet
TEST(ObstacleValidation, RejectsNaNPosition) {
  ObstacleSet set;
  Obstacle o;
  o.position.y() = kNaN;
  EXPECT_TRUE(rejects([&] { set.push_back(o); }, "obstacles[0].position[1]", "nan", "must be finite"));
  EXPECT_EQ(set.size(), 0);
}

TEST(ObstacleValidation, RejectsNonFiniteVelocity) {
  ObstacleSet set;
  Obstacle o;
  o.velocity.x() = kInf;
  EXPECT_TRUE(rejects([&] { set.push_back(o); }, "obstacles[0].velocity[0]", "inf", "must be finite"));
}

TEST(ObstacleValidation, RejectsNegativeOrZeroSize) {
  ObstacleSet set;
  set.push_back(Obstacle{});
  Obstacle o;
  o.size = Vector3(0.2, 0.2, -0.15);
  EXPECT_TRUE(rejects([&] { set.push_back(o); }, "obstacles[1].size[2]", "-0.15", "must be > 0"));
  o.size = Vector3(0.0, 0.2, 0.2);
  EXPECT_TRUE(rejects([&] { set.set(0, o); }, "obstacles[0].size[0]", "0", "must be > 0"));
  EXPECT_EQ(set.size(), 1);
  EXPECT_EQ(set[0].size, Obstacle{}.size);  // the slot kept its obstacle
}

TEST(ObstacleValidation, RejectsNegativeUncertainty) {
  ObstacleSet set;
  Obstacle o;
  o.uncertainty = -0.02;
  EXPECT_TRUE(rejects([&] { set.push_back(o); }, "obstacles[0].uncertainty", "-0.02", "must be >= 0"));
}

TEST(ObstacleValidation, RejectsNonPositiveMinimumDistance) {
  ObstacleSet set;
  Obstacle o;
  o.d_min = 0.0;
  EXPECT_TRUE(rejects([&] { set.push_back(o); }, "obstacles[0].d_min", "0", "must be > 0"));
  o.d_min = -0.3;
  EXPECT_TRUE(rejects([&] { set.push_back(o); }, "obstacles[0].d_min", "-0.3", "must be > 0"));
}

TEST(ObstacleValidation, RejectsNegativeWeight) {
  ObstacleSet set;
  Obstacle o;
  o.weight = -5.0;
  EXPECT_TRUE(rejects([&] { set.push_back(o); }, "obstacles[0].weight", "-5", "must be >= 0"));
  o.weight = 0.0;  // a zero weight switches the cost off for that obstacle: allowed
  EXPECT_NO_THROW(set.push_back(o));
}

TEST(ObstacleSetValidation, RejectsMoreThanCapacityObstacles) {
  ObstacleSet set;
  for (int i = 0; i < kMaxObstacles; ++i) set.push_back(Obstacle{});
  EXPECT_TRUE(rejects([&] { set.push_back(Obstacle{}); }, "ObstacleSet.size", fmt::format("{}", kMaxObstacles + 1),
                      fmt::format("must be <= {}", kMaxObstacles)));
  EXPECT_EQ(set.size(), kMaxObstacles);
  EXPECT_TRUE(rejects([&] { set.set(kMaxObstacles, Obstacle{}); }, "ObstacleSet.index",
                      fmt::format("{}", kMaxObstacles)));
}

TEST(ObstacleSetValidation, RejectsAnIndexThatIsNeitherASlotNorTheEnd) {
  ObstacleSet set;
  set.push_back(Obstacle{});
  EXPECT_TRUE(rejects([&] { set.set(2, Obstacle{}); }, "ObstacleSet.index", "2", "must lie in [0, 1]"));
  EXPECT_TRUE(rejects([&] { set.set(-1, Obstacle{}); }, "ObstacleSet.index", "-1"));
  EXPECT_NO_THROW(set.set(1, Obstacle{}));  // == size(): appends
  EXPECT_EQ(set.size(), 2);
}

// ---------------------------------------------------------------- EllipsoidShaping
TEST(EllipsoidShapingValidation, RejectsNonPositiveBoxScale) {
  EllipsoidShaping s;
  s.box_scale = 0.0;
  EXPECT_TRUE(rejects([&] { ObstacleSet set(s); }, "EllipsoidShaping.box_scale", "0", "must be > 0"));
}

TEST(EllipsoidShapingValidation, RejectsNegativeBodyRadius) {
  EllipsoidShaping s;
  s.body_radius = -0.32;
  EXPECT_TRUE(rejects([&] { ObstacleSet set(s); }, "EllipsoidShaping.body_radius", "-0.32", "must be >= 0"));
}

TEST(EllipsoidShapingValidation, RejectsNegativeBodyAspect) {
  EllipsoidShaping s;
  s.body_aspect = -0.5;
  EXPECT_TRUE(rejects([&] { ObstacleSet set(s); }, "EllipsoidShaping.body_aspect", "-0.5", "must be >= 0"));
}

TEST(EllipsoidShaping, BodyAspectScalesOnlyTheVerticalPadding) {
  Obstacle cube;  // 0.2 m, at rest, certain
  EllipsoidShaping s;
  const Vector3 sphere = s.semi_axes(cube);
  EXPECT_NEAR(sphere.x(), 0.5 * std::sqrt(3.0) * 0.2 + 0.32, 1e-15);
  EXPECT_EQ(sphere.x(), sphere.z());
  s.body_aspect = 0.25;
  const Vector3 flat = s.semi_axes(cube);
  EXPECT_EQ(flat.x(), sphere.x());
  EXPECT_EQ(flat.y(), sphere.y());
  EXPECT_NEAR(flat.z(), sphere.z() - 0.75 * 0.32, 1e-15);
}

TEST(EllipsoidShapingValidation, RejectsNegativeUncertaintyGain) {
  EllipsoidShaping s;
  s.uncertainty_gain = -3.0;
  EXPECT_TRUE(rejects([&] { ObstacleSet set(s); }, "EllipsoidShaping.uncertainty_gain", "-3", "must be >= 0"));
}

TEST(EllipsoidShapingValidation, RejectsBadVelocityTime) {
  EllipsoidShaping s;
  s.velocity_time = kNaN;
  EXPECT_TRUE(rejects([&] { ObstacleSet set(s); }, "EllipsoidShaping.velocity_time", "nan", "must be finite"));
  s.velocity_time = -0.5;
  EXPECT_TRUE(rejects([&] { ObstacleSet set(s); }, "EllipsoidShaping.velocity_time", "-0.5", "must be >= 0"));
}

TEST(EllipsoidShapingValidation, RejectedShapingLeavesTheWeightsUnchanged) {
  ObstacleSet set;
  set.push_back(Obstacle{});
  const Vector3 w = set.weights(0);
  EllipsoidShaping s;
  s.body_radius = -1.0;
  EXPECT_TRUE(rejects([&] { set.set_shaping(s); }, "EllipsoidShaping.body_radius", "-1"));
  EXPECT_EQ(set.weights(0), w);
  EXPECT_EQ(set.shaping().body_radius, EllipsoidShaping{}.body_radius);
}

// ---------------------------------------------------------------- NavigationCost
TEST(NavigationCostValidation, RejectsANonPsdQ) {
  NavigationCost::Weight Q = NavigationCost::default_Q();
  Q(0, 1) = Q(1, 0) = 200.0;  // eigenvalues 100 -+ 200 in that block
  const double lmin = Eigen::SelfAdjointEigenSolver<NavigationCost::Weight>(Q).eigenvalues().minCoeff();
  ASSERT_NEAR(lmin, -100.0, 1e-9);
  EXPECT_TRUE(rejects([&] { NavigationCost term(Q); }, "NavigationCost.Q", "(matrix)",
                      fmt::format("must be positive semidefinite (smallest eigenvalue {})", lmin)));
}

TEST(NavigationCostValidation, RejectsANonPsdTerminalQ) {
  NavigationCost::Weight QN = NavigationCost::default_QN();
  QN(8, 8) = -1.0;
  EXPECT_TRUE(rejects([&] { NavigationCost term(NavigationCost::default_Q(), QN); }, "NavigationCost.Q_N",
                      "(matrix)", "smallest eigenvalue -1"));
}

TEST(NavigationCostValidation, RejectsANonSymmetricQ) {
  NavigationCost::Weight Q = NavigationCost::default_Q();
  Q(2, 5) = 0.5;  // Q(5, 2) stays 0
  EXPECT_TRUE(rejects([&] { NavigationCost term(Q); }, "NavigationCost.Q(5, 2)", "0",
                      "must be symmetric, but entry (2, 5) is 0.5"));
}

TEST(NavigationCostValidation, RejectsANonFiniteQ) {
  NavigationCost::Weight Q = NavigationCost::default_Q();
  Q(3, 3) = kInf;  // linear index 30
  EXPECT_TRUE(rejects([&] { NavigationCost term(Q); }, "NavigationCost.Q[30]", "inf", "must be finite"));
}

TEST(NavigationCostValidation, RejectedWeightsLeaveTheTermUnchanged) {
  NavigationCost term;
  term.set_reference(M::State::Zero());
  const M::State x = M::State::Constant(0.5);
  NavigationCost::Residual before, after;
  term.evaluate({1, 0.2, false}, x, M::Input::Zero(), before, nullptr, nullptr);
  NavigationCost::Weight bad = NavigationCost::default_QN();
  bad(0, 0) = -1.0;
  // A valid Q with an invalid Q_N: nothing may change, neither Q() nor the residual.
  EXPECT_THROW(term.set_weights(4.0 * NavigationCost::default_Q(), bad), InvalidArgument);
  EXPECT_EQ(term.Q(), NavigationCost::default_Q());
  term.evaluate({1, 0.2, false}, x, M::Input::Zero(), after, nullptr, nullptr);
  EXPECT_EQ(after, before);
}

TEST(NavigationCostValidation, RejectsAWrongNodeIndex) {
  NavigationCost term;
  term.set_horizon(10);
  const M::State ref = M::State::Constant(1.0);
  EXPECT_TRUE(rejects([&] { term.set_reference(11, ref); }, "NavigationCost.node", "11", "must lie in [0, 10]"));
  EXPECT_TRUE(rejects([&] { term.set_reference(-1, ref); }, "NavigationCost.node", "-1", "must lie in [0, 10]"));
  EXPECT_NO_THROW(term.set_reference(10, ref));
}

TEST(NavigationCostValidation, RejectsANaNReference) {
  NavigationCost term;
  term.set_horizon(10);
  M::State ref = M::State::Zero();
  ref[M::kVy] = kNaN;
  EXPECT_TRUE(rejects([&] { term.set_reference(3, ref); }, "NavigationCost.x_ref[node 3][4]", "nan", "must be finite"));
  EXPECT_TRUE(term.reference(3).allFinite());  // the old reference stays
  ref[M::kVy] = 0.0;
  ref[M::kYaw] = -kInf;
  EXPECT_TRUE(rejects([&] { term.set_reference(ref); }, "NavigationCost.x_ref[8]", "-inf", "must be finite"));
}

TEST(NavigationCostValidation, RejectsAnEmptyHorizon) {
  NavigationCost term;
  EXPECT_TRUE(rejects([&] { term.set_horizon(0); }, "NavigationCost.horizon", "0", "must be >= 1"));
  EXPECT_EQ(term.horizon(), 0);
}

// ---------------------------------------------------------------- ActionCost, AvoidanceCost
TEST(ActionCostValidation, RejectsANegativeREntry) {
  ActionCost::Weight R = ActionCost::default_R();
  R(2, 2) = -100.0;
  EXPECT_TRUE(rejects([&] { ActionCost term(R); }, "ActionCost.R", "(matrix)", "smallest eigenvalue -100"));
  ActionCost term;
  EXPECT_THROW(term.set_weight(R), InvalidArgument);
  EXPECT_EQ(term.R(), ActionCost::default_R());
}

TEST(ActionCostValidation, RejectsANaNReference) {
  ActionCost term;
  M::Input u_ref = M().hover_input();
  u_ref[M::kThrust] = kNaN;
  EXPECT_TRUE(rejects([&] { term.set_reference(u_ref); }, "ActionCost.u_ref[0]", "nan", "must be finite"));
  EXPECT_EQ(term.reference(), M().hover_input());
}

TEST(AvoidanceCostValidation, RejectsANonPositiveRegularization) {
  EXPECT_TRUE(rejects([] { AvoidanceCost term(0.0); }, "AvoidanceCost.regularization", "0", "must be > 0"));
  AvoidanceCost term;
  EXPECT_TRUE(rejects([&] { term.set_regularization(-0.01); }, "AvoidanceCost.regularization", "-0.01"));
  EXPECT_EQ(term.regularization(), 0.01);
}

}  // namespace
}  // namespace sightline
