#pragma once
// Classic fourth-order Runge-Kutta over one shooting interval, with forward sensitivities
// A = dPhi/dx and B = dPhi/du propagated through the stages (exact derivative of the
// discrete map, which is what Gauss-Newton SQP linearises). Small fixed-size products use
// lazyProduct: for 9x9x9 Eigen would otherwise take its dynamic GEMM path (rows + cols + depth
// above EIGEN_GEMM_TO_COEFFBASED_THRESHOLD), several times slower at this size.

#include <array>
#include <vector>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"
#include "sightline/models/dynamics_model.hpp"

namespace sightline {

struct Rk4Settings {
  int substeps = 1;  ///< RK4 steps per shooting interval [-] (the paper: one per 0.2 s)

  void validate() const {
    if (substeps < 1) throw InvalidArgument("Rk4Settings.substeps", fmt::format("{}", substeps), "must be >= 1");
  }
};

/// x+ = Phi(x, u) for any DynamicsModel. Allocation-free.
template <DynamicsModel Model>
class Rk4 {
 public:
  using State = typename Model::State;
  using Input = typename Model::Input;
  using StateJacobian = typename Model::StateJacobian;
  using InputJacobian = typename Model::InputJacobian;

  explicit Rk4(const Rk4Settings& s = {}) : s_(s) { s_.validate(); }
  [[nodiscard]] const Rk4Settings& settings() const noexcept { return s_; }

  void integrate(const Model& m, const State& x, const Input& u, double dt, State& x_next) const {
    const double h = dt / s_.substeps;
    State xs = x, k1, k2, k3, k4, xt;
    for (int i = 0; i < s_.substeps; ++i) {
      m.dynamics(xs, u, k1);
      xt = xs + 0.5 * h * k1;
      m.dynamics(xt, u, k2);
      xt = xs + 0.5 * h * k2;
      m.dynamics(xt, u, k3);
      xt = xs + h * k3;
      m.dynamics(xt, u, k4);
      xs += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    x_next = xs;
  }

  void integrate(const Model& m, const State& x, const Input& u, double dt, State& x_next, StateJacobian& A,
                 InputJacobian& B) const {
    // A model may give one step with its sensitivities itself, by its structure
    // (QuadrotorModel::rk4_step); substeps compose by the chain rule.
    if constexpr (requires { m.rk4_step(x, u, dt, x_next, A, B); }) {
      const double h = dt / s_.substeps;
      m.rk4_step(x, u, h, x_next, A, B);
      for (int i = 1; i < s_.substeps; ++i) {
        const State xs = x_next;
        StateJacobian Ai;
        InputJacobian Bi;
        m.rk4_step(xs, u, h, x_next, Ai, Bi);
        B = (Ai.lazyProduct(B) + Bi).eval();
        A = Ai.lazyProduct(A).eval();
      }
      return;
    }
    // A model may declare that its first `ignored_leading_states` states do not enter f (the
    // quadrotor's positions): then A keeps its first columns as unit vectors and only the
    // others are propagated. Checked at every stage (the first columns of the stage Jacobian
    // are exactly zero); if not, the full propagation runs instead.
    if constexpr (requires { Model::ignored_leading_states; }) {
      constexpr int z = Model::ignored_leading_states;
      static_assert(z >= 0 && z < Model::nx, "ignored_leading_states must lie in [0, nx)");
      if constexpr (z > 0) {
        if (integrate_columns<z>(m, x, u, dt, x_next, A, B)) return;
      }
    }
    integrate_columns<0>(m, x, u, dt, x_next, A, B);
  }

  static constexpr int nz = Model::nx + Model::nu;
  using Hessian = Matrix<nz, nz>;

  /// Storage for curvature(): four stages per substep, sized once (curvature_workspace()) so
  /// that the evaluation itself does not allocate.
  struct CurvatureWorkspace {
    struct Stage {
      State y;                         // the stage's argument
      Matrix<Model::nx, nz> Y;         // d y / d(x, u)
      StateJacobian A;                 // df/dx at y
    };
    std::vector<Stage> stages;
  };
  [[nodiscard]] CurvatureWorkspace curvature_workspace() const {
    CurvatureWorkspace ws;
    ws.stages.resize(4 * static_cast<std::size_t>(s_.substeps));
    return ws;
  }

  /// H += d^2 (lambda' Phi(x, u)) / d(x, u)^2, exactly (to round-off): the second-order adjoint
  /// of the scheme. Every operation of RK4 is linear except the stage evaluations k_j = f(y_j),
  /// so the Hessian is sum_j Y_j' (wbar_j . f'') Y_j with Y_j = dy_j/d(x, u) from the forward
  /// sensitivities and wbar_j the adjoint of k_j (docs/solver.md, "Exact Hessian"). Needs
  /// the model's dynamics_curvature(); allocation-free with a workspace from
  /// curvature_workspace() (a smaller one is grown).
  void curvature(const Model& m, const State& x, const Input& u, double dt, const State& lambda,
                 CurvatureWorkspace& ws, Hessian& H) const {
    State x_next;
    StateJacobian A;
    InputJacobian B;
    integrate(m, x, u, dt, x_next, A, B, lambda, ws, H);
  }

  /// integrate() with sensitivities and curvature() in one pass: x_next is bitwise the same
  /// as without them, A and B equal the other overload's to round-off. With the model's
  /// ignored_leading_states (as integrate() above) those columns of the sensitivities and
  /// those rows and columns of H are skipped: they are unit vectors and zeros exactly.
  void integrate(const Model& m, const State& x, const Input& u, double dt, State& x_next, StateJacobian& A,
                 InputJacobian& B, const State& lambda, CurvatureWorkspace& ws, Hessian& H) const {
    // A model may give one step with its sensitivities and curvature itself
    // (QuadrotorModel::rk4_step with lambda): taken for one substep; with several, the
    // generic pass below composes them.
    if constexpr (requires { m.rk4_step(x, u, dt, x_next, A, B, lambda, H); }) {
      if (s_.substeps == 1) {
        m.rk4_step(x, u, dt, x_next, A, B, lambda, H);
        return;
      }
    }
    if (ws.stages.size() < 4 * static_cast<std::size_t>(s_.substeps)) ws = curvature_workspace();
    if constexpr (requires { Model::ignored_leading_states; }) {
      constexpr int z = Model::ignored_leading_states;
      static_assert(z >= 0 && z < Model::nx, "ignored_leading_states must lie in [0, nx)");
      if constexpr (z > 0 && curvature_skips<z>()) {
        if (curvature_columns<z>(m, x, u, dt, x_next, A, B, lambda, ws, H)) return;
      }
    }
    curvature_columns<0>(m, x, u, dt, x_next, A, B, lambda, ws, H);
  }

 private:
  /// Every curvature variable lies at or after state z (so skipping the first z is exact).
  template <int z>
  static constexpr bool curvature_skips() {
    for (const int v : Model::curvature_variables)
      if (v < z) return false;
    return true;
  }

  /// The one-pass integrate(..., H) on the sensitivity columns z.. of (x, u) only: the first z
  /// columns of A stay unit vectors and H's first z rows and columns are not touched. false (and
  /// H unchanged, x_next, A, B unusable) when a stage Jacobian depends on the first z states.
  template <int z>
  bool curvature_columns(const Model& m, const State& x, const Input& u, double dt, State& x_next,
                         StateJacobian& A, InputJacobian& B, const State& lambda, CurvatureWorkspace& ws,
                         Hessian& H) const {
    constexpr int nx = Model::nx;
    constexpr int r = nz - z;  // the columns propagated: states z.., then the inputs
    using Cols = Matrix<nx, r>;
    const double h = dt / s_.substeps;
    // Forward: the stage arguments and their sensitivities (Y's columns z.. in the workspace).
    // Zero-initialised although every entry is written before it is read: GCC's -O1
    // -Wmaybe-uninitialized (the TSan pass) cannot see that through the j == 0 branch.
    State xs = x, k = State::Zero(), sum = State::Zero();
    Cols S = Cols::Zero(), K = Cols::Zero(), Ssum = Cols::Zero();
    for (int i = 0; i < nx - z; ++i) S(z + i, i) = 1.0;
    InputJacobian Bk;
    const double c[4] = {0.0, 0.5 * h, 0.5 * h, h};
    const double w[4] = {1.0, 2.0, 2.0, 1.0};
    for (int i = 0; i < s_.substeps; ++i) {
      for (int j = 0; j < 4; ++j) {
        auto& st = ws.stages[static_cast<std::size_t>(4 * i + j)];
        auto Y = st.Y.template rightCols<r>();
        if (j == 0) {
          st.y = xs;
          Y = S;
        } else {
          st.y = xs + c[j] * k;
          Y = S + c[j] * K;
        }
        m.dynamics(st.y, u, k, st.A, Bk);
        if constexpr (z > 0) {
          if (!(st.A.template leftCols<z>().cwiseAbs().sum() == 0.0)) return false;
        }
        product(st.A, Y, K);
        K.template rightCols<Model::nu>() += Bk;
        if (j == 0) {
          sum = k;
          Ssum = K;
        } else {
          sum += w[j] * k;
          Ssum += w[j] * K;
        }
      }
      xs += (h / 6.0) * sum;
      S += (h / 6.0) * Ssum;
    }
    x_next = xs;
    A.template leftCols<z>().setIdentity();
    A.template rightCols<nx - z>() = S.template leftCols<nx - z>();
    B = S.template rightCols<Model::nu>();
    // Backward: lb is the adjoint of the substep's end state, wb that of the stage's k.
    constexpr auto& vars = Model::curvature_variables;
    constexpr int nv = static_cast<int>(vars.size());
    State lb = lambda, wb, yb = State::Zero();
    typename Model::Curvature C;
    Matrix<nv, r> P;
    Matrix<nv, r> CP;
    auto Hr = H.template bottomRightCorner<r, r>();
    for (int i = s_.substeps - 1; i >= 0; --i) {
      State adj = lb;
      for (int j = 3; j >= 0; --j) {
        const auto& st = ws.stages[static_cast<std::size_t>(4 * i + j)];
        // k_j feeds the sum with weight h w_j / 6 and stage j + 1's argument with c_{j+1}.
        wb = (h * w[j] / 6.0) * lb;
        if (j < 3) wb += c[j + 1] * yb;
        m.dynamics_curvature(st.y, u, wb, C);
        yb.noalias() = st.A.transpose() * wb;
        adj += yb;
        // Y_j' C Y_j over the curvature variables: the rows of Y_j for states, unit rows for
        // inputs. Fixed-size (vectorised) products over all columns: cheaper at this size than
        // skipping the zero ones at run time.
        for (int a = 0; a < nv; ++a) {
          if (vars[a] < nx) {
            P.row(a) = st.Y.template rightCols<r>().row(vars[a]);
          } else {
            P.row(a).setZero();
            P(a, vars[a] - z) = 1.0;
          }
        }
        CP.noalias() = C.lazyProduct(P);
        Hr.noalias() += P.transpose().lazyProduct(CP);
      }
      lb = adj;
      yb.setZero();
    }
    return true;
  }

  /// RK4 with sensitivities, propagating only the columns z.. of A (the first z stay unit
  /// vectors). false (A, B, x_next unusable) when a stage Jacobian depends on the first z states.
  template <int z>
  bool integrate_columns(const Model& m, const State& x, const Input& u, double dt, State& x_next, StateJacobian& A,
                         InputJacobian& B) const {
    constexpr int nx = Model::nx;
    constexpr int r = nx - z;
    using Cols = Eigen::Matrix<double, nx, r>;
    const double h = dt / s_.substeps;
    State xs = x, k, xt;
    StateJacobian Ak;       // stage Jacobian
    Cols Kx, Sx, Xs_x;      // stage sensitivity, running sum, stage state (columns z..)
    InputJacobian Bk, Ku, Su, Xs_u;
    A.setIdentity();
    B.setZero();
    auto Ar = A.template rightCols<r>();
    const auto depends_on_ignored = [&]() {
      if constexpr (z == 0) return false;
      else return !(Ak.template leftCols<z>().cwiseAbs().sum() == 0.0);
    };
    for (int i = 0; i < s_.substeps; ++i) {
      // Stage 1. In the first substep A = I and B = 0 exactly, so Kx = Ak and Ku = Bk (the
      // same numbers the products give, without them).
      m.dynamics(xs, u, k, Ak, Bk);
      if (depends_on_ignored()) return false;
      if (i == 0) {
        Kx = Ak.template rightCols<r>();
        Ku = Bk;
      } else {
        Xs_x = Ar;
        product(Ak, Xs_x, Kx);
        product(Ak, B, Ku);
        Ku += Bk;
      }
      State sum = k;
      Sx = Kx;
      Su = Ku;
      // Stages 2 and 3 at the midpoint, stage 4 at the end.
      const double c[3] = {0.5 * h, 0.5 * h, h};
      const double w[3] = {2.0, 2.0, 1.0};
      for (int j = 0; j < 3; ++j) {
        xt = xs + c[j] * k;
        Xs_x = Ar + c[j] * Kx;
        Xs_u = B + c[j] * Ku;
        m.dynamics(xt, u, k, Ak, Bk);
        if (depends_on_ignored()) return false;
        product(Ak, Xs_x, Kx);
        product(Ak, Xs_u, Ku);
        Ku += Bk;
        sum += w[j] * k;
        Sx += w[j] * Kx;
        Su += w[j] * Ku;
      }
      xs += (h / 6.0) * sum;
      Ar += (h / 6.0) * Sx;
      B += (h / 6.0) * Su;
    }
    x_next = xs;
    return true;
  }

  /// out = A X, through the model's structured product when it has one.
  template <class In, class Out>
  static void product(const StateJacobian& A, const In& X, Out& out) {
    if constexpr (requires { Model::jacobian_product(A, X, out); }) {
      Model::jacobian_product(A, X, out);
    } else {
      out.noalias() = A.lazyProduct(X);
    }
  }

  Rk4Settings s_;
};

}  // namespace sightline
