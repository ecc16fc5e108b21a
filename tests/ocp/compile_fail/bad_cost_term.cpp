// A cost term whose state Jacobian has the wrong width for the model: naming Ocp with it must
// fail with the concept's name (tests/ocp/CMakeLists.txt); without SIGHTLINE_COMPILE_FAIL the
// right width compiles.
#include <sightline/costs/tracking_cost.hpp>
#include <sightline/models/quadrotor_model.hpp>
#include <sightline/ocp/ocp.hpp>

namespace {
#ifdef SIGHTLINE_COMPILE_FAIL
constexpr int kWidth = 8;  // the quadrotor has 9 states
#else
constexpr int kWidth = 9;
#endif
struct Altitude : sightline::TermBase, sightline::TermTypes<1, kWidth, 4> {
  Altitude() : TermBase("altitude") {}
  bool active_at(const sightline::NodeContext&) const { return true; }
  void evaluate(const sightline::NodeContext&, const sightline::Vector<9>& x, const sightline::Vector<4>&,
                Residual& r, JacobianX* Jx, JacobianU* Ju) const {
    r[0] = x[2] - 1.0;
    if (Jx) Jx->setZero();
    if (Ju) Ju->setZero();
  }
};
}  // namespace

int probe() {
  sightline::Ocp<sightline::QuadrotorModel, Altitude> ocp;
  return ocp.horizon();
}
