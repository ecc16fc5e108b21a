#pragma once
// A path-constraint term with a bug: it declares one row (max_rows = 1) and appends `Appended`
// rows of x[0] - i, so that PathRows::add's overflow handling can be tested on any model whose
// state has NX entries (tests/ocp/test_ocp.cpp, tests/solvers/test_rti_solver.cpp).
#include <string_view>

#include "sightline/constraints/path_constraint.hpp"
#include "sightline/core/types.hpp"

namespace sightline_test {

template <int NX, int Appended>
struct OverfullRows {
  static constexpr int max_rows = 1, max_slacks = 0, max_two_sided_rows = 0;
  sightline::SlackPenalty penalty{};
  std::string_view name() const { return "overfull"; }
  const sightline::SlackPenalty& slack_penalty() const { return penalty; }
  int slacks_in_use() const { return 0; }
  template <class Rows>
  void append_rows(const sightline::NodeContext&, const sightline::Vector<NX>& x, Rows& rows, int,
                   bool jacobian) const {
    for (int i = 0; i < Appended; ++i) {
      const int r = rows.add(x[0] - i, -sightline::kInf, 10.0, -1);
      if (jacobian) rows.J.row(r) = sightline::Vector<NX>::Unit(0).transpose();
    }
  }
};

}  // namespace sightline_test
