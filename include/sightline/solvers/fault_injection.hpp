#pragma once
// Fault injection for robustness tests and the soak (sim/soak.hpp, docs/reliability.md):
// forces a solver's (RtiSolver, SqpSolver) next QPs and Ipopt fallback stages to fail, so
// that the failure policy (last plan, fallback, hover) can be exercised on purpose. Not part of the solver's API: the
// solver and its NlpFallback (solvers/failure_policy.hpp) each keep a counter and let this
// header at them.

#include <algorithm>

#include "sightline/solvers/shooting_solver.hpp"

namespace sightline {

namespace detail {
struct FaultInjection {
  template <class OcpT>
  static void inject(ShootingSolver<OcpT>& s, int qp, int fallback) noexcept {
    s.forced_qp_failures_ += std::max(0, qp);
    s.nlp_fallback_.forced_failures_ += std::max(0, fallback);
  }
};
}  // namespace detail

/// The next `qp` QP solves of `solver` report QpStatus::max_iterations whatever they computed,
/// and its next `fallback` Ipopt fallback stages report failure without running. Counts add up;
/// negative counts add nothing. Allocation-free.
template <class OcpT>
void inject_failures(ShootingSolver<OcpT>& solver, int qp, int fallback = 0) noexcept {
  detail::FaultInjection::inject(solver, qp, fallback);
}

}  // namespace sightline
