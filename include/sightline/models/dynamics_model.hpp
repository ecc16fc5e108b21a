#pragma once
// The contract a dynamics model meets to be integrated (Rk4) and optimised over (Ocp).

#include <concepts>

#include "sightline/core/types.hpp"

namespace sightline {

/// A continuous-time model xdot = f(x, u) with its Jacobians:
///  - `nx`, `nu`: state and input sizes, known at compile time (> 0);
///  - `State`, `Input`, `StateJacobian`, `InputJacobian`: Vector<nx>, Vector<nu>,
///    Matrix<nx, nx>, Matrix<nx, nu>;
///  - `dynamics(x, u, xdot)` and `dynamics(x, u, xdot, A, B)` with A = df/dx, B = df/du.
/// Optional, detected where they are used: `hover_input()` (the problem's default input and
/// the failure policy's last resort), `input_lower_bound()` / `input_upper_bound()` (default
/// input box), `dynamics_curvature(x, u, lambda, C)` (the exact Hessian's dynamics part in
/// closed form), `rk4_step(...)` and `ignored_leading_states` (structure Rk4 exploits).
template <class M>
concept DynamicsModel =
    requires {
      { M::nx } -> std::convertible_to<int>;
      { M::nu } -> std::convertible_to<int>;
      typename M::State;
      typename M::Input;
      typename M::StateJacobian;
      typename M::InputJacobian;
    } && (M::nx > 0) && (M::nu > 0) && std::same_as<typename M::State, Vector<M::nx>> &&
    std::same_as<typename M::Input, Vector<M::nu>> && std::same_as<typename M::StateJacobian, Matrix<M::nx, M::nx>> &&
    std::same_as<typename M::InputJacobian, Matrix<M::nx, M::nu>> &&
    requires(const M& m, const typename M::State& x, const typename M::Input& u, typename M::State& xdot,
             typename M::StateJacobian& A, typename M::InputJacobian& B) {
      m.dynamics(x, u, xdot);
      m.dynamics(x, u, xdot, A, B);
    };

}  // namespace sightline
