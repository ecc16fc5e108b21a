#pragma once
// Full condensing of the multiple-shooting Gauss-Newton QP onto the inputs (plus slacks):
//   dx_k = Phi_k dx0 + abar_k + sum_{j<k} G_kj du_j,
// built in O(N^2). The Hessian's blocks come from the backward recursion of the cost-to-go
//   P_N = Q_N,  P_k = Q_k + A_k' P_{k+1} A_k,  M_k = S_k + B_k' P_{k+1} A_k,
//   H_kk = R_k + B_k' P_{k+1} B_k,  H_kj = M_k G_kj (k > j),  F_k = M_k Phi_k,
// so the O(N^2) part is one 4x9x4 product per block (docs/performance.md). Everything that does not depend on the new initial
// state is done in condense(); the x0-dependent parts are kept as matrices F (gradient) and
// E (row bounds), so that feedback costs two matrix-vector products. Fixed-size block products
// use lazyProduct (coefficient-based), not Eigen's GEMM path, which is slow at 9x9x4.

#include <array>
#include <vector>

#include <Eigen/Core>

#include "sightline/ocp/ocp.hpp"

namespace sightline {

template <int NX, int NU, int NS>
class Condenser {
 public:
  using StateMat = Matrix<NX, NX>;
  using InputMat = Matrix<NX, NU>;
  using Quadratic = NodeQuadratic<NX, NU>;
  using Rows = PathRows<NX>;

  /// Rows of the dense QP that path constraints can take at one node: a soft two-sided row
  /// becomes two one-sided rows.
  static constexpr int rows_per_node = Rows::capacity + 2;

  explicit Condenser(int N) : N_(N) {
    nU_ = NU * N;
    n_ = nU_ + NS;
    m_ = N * rows_per_node + NU * (N - 1);
    A.resize(N);
    B.resize(N);
    d.resize(N);
    quad.resize(N + 1);
    rows.resize(N + 1);
    Phi_.resize(N + 1);
    abar_.resize(N + 1);
    G_.resize(static_cast<std::size_t>(N) * N);
    lam_.resize(N + 1);
    M_.resize(N);
    H.setZero(n_, n_);
    g0.setZero(n_);
    F.setZero(n_, NX);
    C.setZero(m_, n_);
    cl0.setZero(m_);
    cu0.setZero(m_);
    E.setZero(m_, NX);
    row_node_.setZero(m_);
    row_index_.setZero(m_);
  }

  [[nodiscard]] int num_variables() const noexcept { return n_; }
  [[nodiscard]] int num_rows() const noexcept { return m_; }
  [[nodiscard]] int num_inputs() const noexcept { return nU_; }
  [[nodiscard]] int rows_used() const noexcept { return m_used_; }
  /// Variables the last condense() used: the inputs, then the slacks in use (slack_used),
  /// compacted; the unused slacks are left out of the QP (their columns are zero).
  [[nodiscard]] int num_active_variables() const noexcept { return n_active_; }
  /// Column of slack s after the inputs in the last condense()'s QP (z[num_inputs() + it]),
  /// or -1 when the slack is not in use.
  [[nodiscard]] int slack_column(int s) const noexcept { return slack_col_[s]; }

  // ---- inputs of condense(), filled by the solver's linearisation
  std::vector<StateMat> A;   ///< dPhi/dx at node k
  std::vector<InputMat> B;   ///< dPhi/du at node k
  std::vector<Vector<NX>> d; ///< defects Phi(x_k, u_k) - x_{k+1}
  std::vector<Quadratic> quad;  ///< GN cost model per node 0..N
  std::vector<Rows> rows;       ///< path rows per node 1..N
  Vector<NS> slack_l1 = Vector<NS>::Zero(), slack_l2 = Vector<NS>::Ones();
  Eigen::Matrix<bool, NS, 1> slack_used = Eigen::Matrix<bool, NS, 1>::Constant(false);
  Vector<NS> slack0 = Vector<NS>::Zero();  ///< current slack values (rows are written in absolute slack)
  Vector<NU> du_max = Vector<NU>::Constant(kInf);
  double levenberg_marquardt = 0.0;

  // ---- outputs: the dense QP  min 1/2 z'Hz + g'z, cl <= C z <= cu, with
  //      g = g0 + F dx0, cl = cl0 - E dx0, cu = cu0 - E dx0, on the leading
  //      num_active_variables() variables and rows_used() rows. The rest of H is a unit
  //      diagonal (a slack fixed at zero keeps the full-size QP positive definite), of g0,
  //      F and C zero, of the row bounds -inf/inf.
  Eigen::MatrixXd H, F, C, E;
  Eigen::VectorXd g0, cl0, cu0;

  /// Builds H, g0, F, C, cl0, cu0, E from the inputs above; `u` are the current inputs (for
  /// the rate rows). Allocation-free.
  template <class InputSeq>
  void condense(const InputSeq& u) {
    const int N = N_;
    // Forward: Phi_k, abar_k (defect propagation) and the sensitivity blocks G_kj.
    Phi_[0].setIdentity();
    abar_[0].setZero();
    for (int k = 0; k < N; ++k) {
      Phi_[k + 1].noalias() = A[k].lazyProduct(Phi_[k]);
      abar_[k + 1].noalias() = A[k] * abar_[k];
      abar_[k + 1] += d[k];
      G(k + 1, k) = B[k];
      for (int j = 0; j < k; ++j) G(k + 1, j).noalias() = A[k].lazyProduct(G(k, j));
    }
    // Cost-to-go recursion: M_k, the diagonal blocks, then H_kj = M_k G_kj below them.
    P_ = quad[N].Q;
    for (int k = N - 1; k >= 0; --k) {
      PA_.noalias() = P_.lazyProduct(A[k]);
      PB_.noalias() = P_.lazyProduct(B[k]);
      M_[k] = quad[k].S;
      M_[k].noalias() += B[k].transpose().lazyProduct(PA_);
      Hb_ = quad[k].R;
      Hb_.noalias() += B[k].transpose().lazyProduct(PB_);
      H.block<NU, NU>(NU * k, NU * k) = 0.5 * (Hb_ + Hb_.transpose());
      if (k > 0) {
        P_ = quad[k].Q;
        P_.noalias() += A[k].transpose().lazyProduct(PA_);
      }
    }
    for (int k = 1; k < N; ++k) {
      for (int j = 0; j < k; ++j) {
        Hb_.noalias() = M_[k].lazyProduct(G(k, j));
        H.block<NU, NU>(NU * k, NU * j) = Hb_;
        H.block<NU, NU>(NU * j, NU * k) = Hb_.transpose();
      }
    }
    for (int i = 0; i < nU_; ++i) H(i, i) += levenberg_marquardt;
    // Gradient and its x0 part: nu_k = Q_k c_k + q_k + A_k' nu_{k+1} with c_k = abar_k (+ Phi_k dx0).
    lam_[N].noalias() = quad[N].Q * abar_[N];
    lam_[N] += quad[N].q;
    for (int k = N - 1; k >= 0; --k) {
      auto gk = g0.segment<NU>(NU * k);
      gk = quad[k].r;
      gk.noalias() += quad[k].S * abar_[k];
      gk.noalias() += B[k].transpose() * lam_[k + 1];
      F.block<NU, NX>(NU * k, 0).noalias() = M_[k].lazyProduct(Phi_[k]);
      if (k > 0) {
        lam_[k].noalias() = quad[k].Q * abar_[k];
        lam_[k] += quad[k].q;
        lam_[k].noalias() += A[k].transpose() * lam_[k + 1];
      }
    }
    // Slacks in use, compacted after the inputs: 1/2 (2 rho2) s^2 + rho1 s.
    n_active_ = nU_;
    for (int s = 0; s < NS; ++s) slack_col_[s] = slack_used[s] ? n_active_++ - nU_ : -1;
    H.bottomRows<NS>().setZero();
    H.rightCols<NS>().setZero();
    g0.tail<NS>().setZero();
    for (int s = 0; s < NS; ++s) {
      if (slack_col_[s] < 0) continue;
      const int c = nU_ + slack_col_[s];
      H(c, c) = 2.0 * slack_l2[s];
      g0[c] = slack_l1[s];
    }
    for (int c = n_active_; c < n_; ++c) H(c, c) = 1.0;
    F.bottomRows<NS>().setZero();
    // Path rows: lower - g - J abar_k <= J G_k U (+- s) <= upper - g - J abar_k, E = J Phi_k.
    C.topRows(m_used_).setZero();
    m_used_ = 0;
    for (int k = 1; k <= N; ++k) {
      const Rows& R = rows[k];
      for (int r = 0; r < R.count; ++r) {
        const bool two_sided = R.lower[r] > -kInf && R.upper[r] < kInf;
        const int s = R.slack[r] >= 0 ? slack_col_[R.slack[r]] : -1;
        const int copies = (s >= 0 && two_sided) ? 2 : 1;
        for (int c = 0; c < copies; ++c) {
          const int row = m_used_++;
          auto Crow = C.row(row);
          for (int j = 0; j < k; ++j) Crow.segment<NU>(NU * j).noalias() = R.J.row(r) * G(k, j);
          E.row(row).noalias() = R.J.row(r).lazyProduct(Phi_[k]);
          const double base = R.g[r] + R.J.row(r).dot(abar_[k]);
          double lo = R.lower[r] > -kInf ? R.lower[r] - base : -kInf;
          double hi = R.upper[r] < kInf ? R.upper[r] - base : kInf;
          if (s >= 0) {
            // soft: lower <= row + s (copy 0) and row - s <= upper (copy 1 of two-sided rows).
            const bool lower_side = two_sided ? c == 0 : R.lower[r] > -kInf;
            C(row, nU_ + s) = lower_side ? 1.0 : -1.0;
            if (lower_side) hi = kInf;
            else lo = -kInf;
          }
          cl0[row] = lo;
          cu0[row] = hi;
          row_node_[row] = k;
          row_index_[row] = r;
        }
      }
    }
    // Input-rate rows: -du - (u_k - u_{k-1}) <= du_k - du_{k-1} <= du - (u_k - u_{k-1}).
    for (int k = 1; k < N; ++k) {
      for (int i = 0; i < NU; ++i) {
        if (du_max[i] >= kInf) continue;
        const int row = m_used_++;
        C(row, NU * k + i) = 1.0;
        C(row, NU * (k - 1) + i) = -1.0;
        E.row(row).setZero();
        const double diff = u[k][i] - u[k - 1][i];
        cl0[row] = -du_max[i] - diff;
        cu0[row] = du_max[i] - diff;
        row_node_[row] = -1;
        row_index_[row] = i;
      }
    }
    for (int row = m_used_; row < m_; ++row) {
      E.row(row).setZero();
      cl0[row] = -kInf;
      cu0[row] = kInf;
    }
  }

  /// g = g0 + F dx0 and the row bounds for this dx0 (into preallocated vectors).
  void feedback_vectors(const Vector<NX>& dx0, Eigen::VectorXd& g, Eigen::VectorXd& cl, Eigen::VectorXd& cu) const {
    g = g0;
    g.noalias() += F * dx0;
    cl = cl0;
    cu = cu0;
    for (int row = 0; row < m_used_; ++row) {
      const double e = E.row(row).dot(dx0);
      if (cl[row] > -kInf) cl[row] -= e;
      if (cu[row] < kInf) cu[row] -= e;
    }
  }

  /// State steps from the input steps: dx_0 = dx0, dx_{k+1} = A_k dx_k + B_k du_k + d_k.
  template <class StepSeq>
  void expand(const Vector<NX>& dx0, const Eigen::VectorXd& z, StepSeq& dx) const {
    dx[0] = dx0;
    for (int k = 0; k < N_; ++k) {
      dx[k + 1].noalias() = A[k] * dx[k];
      dx[k + 1].noalias() += B[k] * z.segment<NU>(NU * k);
      dx[k + 1] += d[k];
    }
  }

  /// Node and row of a dense row (node -1 for rate rows).
  [[nodiscard]] int row_node(int row) const { return row_node_[row]; }
  [[nodiscard]] int row_index(int row) const { return row_index_[row]; }

 private:
  InputMat& G(int k, int j) { return G_[static_cast<std::size_t>(k - 1) * N_ + j]; }
  const InputMat& G(int k, int j) const { return G_[static_cast<std::size_t>(k - 1) * N_ + j]; }

  int N_, nU_, n_, m_, m_used_ = 0, n_active_ = 0;
  std::array<int, NS> slack_col_{};
  std::vector<StateMat> Phi_;
  std::vector<Vector<NX>> abar_, lam_;
  std::vector<InputMat> G_;
  std::vector<Matrix<NU, NX>> M_;
  Matrix<NU, NU> Hb_;
  StateMat P_, PA_;
  InputMat PB_;
  Eigen::VectorXi row_node_, row_index_;
};

}  // namespace sightline
