// A path constraint without slack_penalty(): naming Ocp with it must fail with the concept's
// name (tests/ocp/CMakeLists.txt); without SIGHTLINE_COMPILE_FAIL it compiles.
#include <string_view>

#include <sightline/constraints/path_constraint.hpp>
#include <sightline/models/quadrotor_model.hpp>
#include <sightline/ocp/ocp.hpp>

namespace {
struct Floor {
  static constexpr int max_rows = 1, max_slacks = 0, max_two_sided_rows = 0;
  std::string_view name() const { return "floor"; }
  int slacks_in_use() const { return 0; }
#ifndef SIGHTLINE_COMPILE_FAIL
  const sightline::SlackPenalty& slack_penalty() const { return penalty; }
#endif
  template <class Rows>
  void append_rows(const sightline::NodeContext&, const sightline::Vector<9>& x, Rows& rows, int, bool jacobian) const {
    const int r = rows.add(x[2], 0.2, sightline::kInf, -1);
    if (jacobian) {
      rows.J.row(r).setZero();
      rows.J(r, 2) = 1.0;
    }
  }
  sightline::SlackPenalty penalty{};
};
}  // namespace

int probe() {
  sightline::Ocp<sightline::QuadrotorModel, Floor> ocp;
  return ocp.horizon();
}
