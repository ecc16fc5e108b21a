// A model without the Jacobian overload of dynamics(): naming Ocp with it must fail with the
// concept's name (tests/ocp/CMakeLists.txt). Without SIGHTLINE_COMPILE_FAIL, the same file
// with the overload must compile: the failure is the defect's, not the file's.
#include <sightline/costs/tracking_cost.hpp>
#include <sightline/ocp/ocp.hpp>

namespace {
struct Integrator {
  static constexpr int nx = 2, nu = 1;
  using State = sightline::Vector<2>;
  using Input = sightline::Vector<1>;
  using StateJacobian = sightline::Matrix<2, 2>;
  using InputJacobian = sightline::Matrix<2, 1>;
  void dynamics(const State& x, const Input& u, State& xd) const { xd << x[1], u[0]; }
#ifndef SIGHTLINE_COMPILE_FAIL
  void dynamics(const State& x, const Input& u, State& xd, StateJacobian& A, InputJacobian& B) const {
    dynamics(x, u, xd);
    A << 0.0, 1.0, 0.0, 0.0;
    B << 0.0, 1.0;
  }
#endif
};
}  // namespace

int probe() {
  sightline::Ocp<Integrator, sightline::InputTrackingCost<2, 1>> ocp(
      Integrator{}, {sightline::InputTrackingCost<2, 1>("effort", sightline::Matrix<1, 1>::Identity(),
                                                        sightline::Vector<1>::Zero())});
  return ocp.horizon();
}
