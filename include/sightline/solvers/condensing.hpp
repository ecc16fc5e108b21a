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
//
// Structure (exploit_structure, on by default), detected at run time from exact zeros and ones
// only, so any model gets the right answer and a model without it the dense path:
//  - a state Jacobian of "double-integrator" form in its first six states (positions p, then
//    velocities v, then the others o; the quadrotor's RK4 map has it exactly):
//        A = [I diag(a) X; 0 I Y; 0 0 Z],
//    which products with A, A' and Phi_k (a product of such matrices has the same form) use:
//    about a third of the multiplications of a dense 9x9 product; where Z is diagonal as well
//    (the other states decoupled from each other: the quadrotor's first-order attitude), the
//    products with Z are diagonal scalings, and Phi_k's Z part is diagonal too;
//  - the symmetry of P_k, of which only the upper blocks are formed;
//  - path rows whose Jacobian ends early (an obstacle's distance row depends on p, or on p
//    and v when swept): their products with G_kj and Phi_k use only those leading columns.
// The results agree with the dense path to rounding (the sums are formed in another order);
// tests/models/test_quadrotor_model.cpp compares the two.
//
// Factor (form_factor): H = U U' with U upper triangular, without forming H, by the backward
// Riccati recursion (the Cholesky factorisation of H in reverse variable order: eliminating
// the last inputs first is minimising over them, docs/solver.md section 3):
//   Pr_N = Q_N,  R_k + B_k' Pr_{k+1} B_k = Ur_k Ur_k' (Ur_k upper),  L_k = S_k + B_k' Pr_{k+1} A_k,
//   W_k = Ur_k^-1 L_k,  Pr_k = Q_k + A_k' Pr_{k+1} A_k - W_k' W_k,
//   U_kk = Ur_k,  U_jk = G_kj' W_k' (j < k),
// O(N) recursion plus one 4x9x4 product per block, where the dense Cholesky of H is O(N^3)
// (323 x 323 at N = 80: docs/performance.md). DenseQp::set_factored_hessian takes U.
// The same recursion gives the gradient's x0 part: with x0 as a variable eliminated after all
// the inputs, the factor of the whole Hessian has the column Phi_k' W_k' for x0 next to u_k's,
// so F = U Fhat with the rows W_k Phi_k of Fhat (docs/solver.md section 3). A condense() that
// forms only U therefore skips the cost-to-go P_k and M_k: they serve H and F alone.
//
// Stage-wise (form_stagewise, for StagewiseQp: solvers/stagewise_qp.hpp): the same recursion
// kept stage by stage (Ur_k, W_k and P_{k+1}) instead of assembled into U, and with form_hessian,
// form_factor and form_rows off nothing of the dense QP is formed but the row layout: O(N) in
// all. stagewise_solve() then solves the LQ problem without the inequalities for any linear
// terms in O(N), one backward and one forward sweep (docs/qp.md, "The stage-wise path").

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <span>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "sightline/constraints/path_constraint.hpp"
#include "sightline/costs/cost_term.hpp"
#include "sightline/solvers/upper_triangular.hpp"

namespace sightline {

/// NX states, NU inputs, NS slacks; NR path rows per node, NT of which can be two-sided (the
/// problem's Ocp::max_rows and max_two_sided_rows).
template <int NX, int NU, int NS, int NR, int NT>
class Condenser {
 public:
  using StateMat = Matrix<NX, NX>;
  using InputMat = Matrix<NX, NU>;
  using Quadratic = NodeQuadratic<NX, NU>;
  using Rows = PathRows<NX, NR>;
  using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

  /// Rows of the dense QP that path constraints can take at one node: a soft two-sided row
  /// becomes two one-sided rows.
  static constexpr int rows_per_node = NR + NT;
  static constexpr int num_states = NX, num_inputs_per_stage = NU, max_slacks = NS;

  [[nodiscard]] int horizon() const noexcept { return N_; }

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
    adj_abar_.resize(N + 1);
    adj_y_.resize(N + 1);
    M_.resize(N);
    kin_.assign(N, 0);
    phi_kin_.assign(N + 1, 0);
    H.setZero(n_, n_);  // form_hessian's default; U when form_factor is set (fit_storage)
    Wr_.resize(N);
    g0.setZero(n_);
    F.setZero(n_, NX);
    Fhat.setZero(n_, NX);  // its slack rows stay zero
    ghat0.setZero(n_);
    udinv_.setOnes(n_);
    fhat_dx_.setZero(n_);
    C.setZero(m_, n_);
    cl0.setZero(m_);
    cu0.setZero(m_);
    E.setZero(m_, NX);
    dirty_rows_ = m_;  // cl0, cu0 start at zero: the first condense() sets them to -inf, inf
    row_node_.setZero(m_);
    row_index_.setZero(m_);
    row_slack_.setConstant(m_, -1);
    row_stage_.setZero(m_);
    row_coef_.setZero(m_);
    row_lo_.setConstant(m_, -kInf);
    row_hi_.setConstant(m_, kInf);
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
  /// Use the structure of A_k, P_k and the path rows where it is present (see the top of the
  /// file); false: dense products throughout (the reference the tests compare with).
  bool exploit_structure = true;
  /// What condense() builds of the Hessian: H itself (form_hessian) and/or its factor U
  /// (form_factor; see the top of the file). What is not formed keeps its last contents.
  bool form_hessian = true;
  bool form_factor = false;
  /// condense() forms the initial state's part of the QP: Phi_k, and from it F (or Fhat) and
  /// E, the products with dx0 in feedback. An SQP whose x_0 is fixed (SqpSolver::solve) has
  /// dx0 = 0 and sets this false, which skips them (about a tenth of a condensation); the
  /// feedback functions then take dx0 = 0 only: any other dx0 gives a NaN gradient and NaN
  /// row bounds, which the QP rejects (invalid_input), never a silently wrong QP.
  bool form_initial_state_part = true;
  /// condense() keeps the Riccati recursion stage by stage for StagewiseQp (top of the file;
  /// stagewise_ok(), stagewise_solve()). With form_hessian, form_factor and form_rows all
  /// false nothing O(N^2) is formed: no sensitivity blocks G_kj, no H, U, C, E, nor the
  /// condensed gradient g0 and F.
  bool form_stagewise = false;
  /// condense() forms C, E, cl0 and cu0 (the dense QP's rows); false: the row layout only
  /// (row_node, row_index, row_slack_column, row_coefficient, row_lower, row_upper).
  bool form_rows = true;

  // ---- outputs: the dense QP  min 1/2 z'Hz + g'z, cl <= C z <= cu, with
  //      g = g0 + F dx0 (= g0 + U Fhat dx0), cl = cl0 - E dx0, cu = cu0 - E dx0, on the leading
  //      num_active_variables() variables and rows_used() rows. The rest of H is a unit
  //      diagonal (a slack fixed at zero keeps the full-size QP positive definite), of g0,
  //      F and C zero, of the row bounds -inf/inf.
  Eigen::MatrixXd H, F;
  /// Row-major: condense() writes them a row at a time, feedback reads E by rows, and
  /// C.transpose() is the column-major C' that DenseQp takes as it lies
  /// (DenseQp::ConstraintsTransposed).
  RowMatrix C, E;
  Eigen::VectorXd g0, cl0, cu0;
  /// form_factor: H = U U', U upper triangular (zero below the diagonal). Where R_k + B_k'
  /// Pr_{k+1} B_k is not positive definite U's diagonal there is 0 (NaN for non-finite data)
  /// and the recursion stops: factor_ok() is false and DenseQp reports not_convex
  /// (invalid_input) as for H.
  Eigen::MatrixXd U;
  /// form_factor: F = U Fhat (top of the file); F itself is formed with H only (form_hessian).
  /// With ghat0 = U^-1 g0, the gradient in the factor's coordinates is U^-1 g = ghat0 + Fhat dx0,
  /// which DenseQp::solve_factored takes (NaN after a factor that failed).
  Eigen::MatrixXd Fhat;
  Eigen::VectorXd ghat0;
  [[nodiscard]] bool factor_ok() const noexcept { return factor_ok_; }

  /// A_k has the double-integrator form of the top of the file (exact zeros and ones in its
  /// first six columns, finite a), for which condense() takes the structured products.
  [[nodiscard]] static bool has_kinematic_form(const StateMat& Ak) { return is_kinematic(Ak); }
  /// ... and its Z block is diagonal (exact zeros off its diagonal): products with Z scale.
  [[nodiscard]] static bool has_diagonal_z_form(const StateMat& Ak) { return form_of(Ak) == kDiagonalZ; }

  /// Sizes H and U for form_hessian and form_factor as they are now and frees the one not
  /// formed (each is n x n: 0.8 MB at N = 80). For a solver that fixes the two at construction
  /// (configuration time; allocates). Without it, condense() sizes a formed one that is empty
  /// on first use, which allocates once.
  void fit_storage() {
    if (!form_hessian) H.resize(0, 0);
    if (!form_factor) U.resize(0, 0);
    if (!form_rows) {
      C.resize(0, 0);
      E.resize(0, 0);
    }
    if (!needs_sensitivities()) std::vector<Matrix<NU, NX>>().swap(G_);
    size_formed();
  }

  /// Builds H (form_hessian) and/or U (form_factor), g0, F, C, cl0, cu0, E from the inputs
  /// above; `u` are the current inputs (for the rate rows). Allocation-free once the formed
  /// matrices are sized (fit_storage(), or the first call).
  template <class InputSeq>
  void condense(const InputSeq& u) {
    if (needs_sizing()) size_formed();
    forward();
    quadratic_part();
    row_part(u);
  }

  /// condense() again after only `quad` has changed since the last one (the same A, B, d,
  /// rows, slacks, du_max, inputs and flags): re-forms what depends on the node models (H and/or
  /// U, F or Fhat, g0, ghat0) and keeps the sensitivities, C, E, cl0 and cu0, which do not.
  /// Bitwise what condense() gives. For a second Hessian model on the same linearisation
  /// (SqpSolver's Gauss-Newton fallback after an exact Hessian that is not convex).
  void recondense_quadratic() {
    if (needs_sizing()) size_formed();
    quadratic_part();
  }

  // ---- convexification of an indefinite Hessian (solvers/convexification.hpp, docs/solver.md,
  //      "Convexification"): they change quad so that the next condense() or
  //      recondense_quadratic() gives a positive definite H. Dense products: they run only after
  //      a factorisation failed. Allocation-free.

  /// Adds weight * max(1, |Q_k|_max) / |J_r|^2 * J_r' J_r to quad[k].Q for every path row r of
  /// node k (1..N) with a non-zero multiplier y[k][r] (the last QP's active rows). Returns
  /// whether anything was added.
  bool convexify_active_rows(double weight, const std::vector<std::array<double, Rows::capacity>>& y) {
    bool any = false;
    for (int k = 1; k <= N_; ++k) {
      const Rows& R = rows[k];
      const auto& yk = y[static_cast<std::size_t>(k)];
      const double scale = std::max(1.0, quad[k].Q.cwiseAbs().maxCoeff());
      for (int r = 0; r < R.count; ++r) {
        const double jn = R.J.row(r).squaredNorm();
        if (yk[static_cast<std::size_t>(r)] == 0.0 || !(jn > 0.0)) continue;
        quad[k].Q.noalias() += (weight * scale / jn) * R.J.row(r).transpose() * R.J.row(r);
        any = true;
      }
    }
    return any;
  }

  /// The backward Riccati recursion of the factor (top of the file) on quad, A and B as they
  /// are, with the inputs split into bound ones (`at_bound[NU k + i]` non-zero: the last QP's
  /// bound multipliers) and free ones. At each stage, with the pivot block Re_k = R_k + B_k'
  /// Pr_{k+1} B_k (+ levenberg_marquardt) of H's factorisation and scale_k = max(1,
  /// |Re_k|_max), the free inputs' block of Re_k must be positive definite (Cholesky pivots at
  /// least floor * scale_k), and the bound inputs' diagonal in R_k gets the smallest shift
  /// that leaves their Schur complement at bound_shift * scale_k: the recursion then nearly
  /// eliminates the free inputs alone, as it would with the bound inputs held, and H is
  /// positive definite. Q_k, S_k, the gradient, the model and the rows never change. Returns
  /// the number of stages changed, or -1 where the Hessian cannot be made positive definite
  /// so: non-finite data, or a stage whose free block is not positive definite (quad then holds
  /// the changes made before it).
  int convexify_inputs(double floor, double bound_shift, std::span<const double> at_bound = {}) {
    using Block = Matrix<NU, NU>;
    int changed = 0;
    StateMat Pr = quad[N_].Q;
    // Positive definite by floor * scale: every pivot of the Cholesky factorisation.
    const auto definite = [](const Eigen::LLT<Block>& llt, double delta) {
      return llt.info() == Eigen::Success && llt.matrixLLT().diagonal().cwiseAbs2().minCoeff() >= delta;
    };
    for (int k = N_ - 1; k >= 0; --k) {
      const Matrix<NU, NX> BtP = B[k].transpose().lazyProduct(Pr);
      Block Re = quad[k].R;
      Re.noalias() += BtP.lazyProduct(B[k]);
      Re = 0.5 * (Re + Re.transpose());
      Re.diagonal().array() += levenberg_marquardt;
      if (!Re.allFinite() || !Pr.allFinite()) return -1;
      const double scale = std::max(1.0, Re.cwiseAbs().maxCoeff());
      // free[i] = 1 for a free input, 0 for one at a bound. The blocks are worked on in
      // fixed-size matrices in which the other inputs' rows and columns are decoupled.
      Vector<NU> free;
      for (int i = 0; i < NU; ++i)
        free[i] = !at_bound.empty() && at_bound[static_cast<std::size_t>(NU * k + i)] != 0.0 ? 0.0 : 1.0;
      const Vector<NU> bound = Vector<NU>::Ones() - free;
      Block Mff = free.asDiagonal() * Re * free.asDiagonal();
      Mff.diagonal() += scale * bound;
      const Eigen::LLT<Block> llt(Mff);
      if (!definite(llt, floor * scale)) return -1;
      Block added = Block::Zero();
      if (bound.any()) {
        // The Schur complement of the free block, Re_bb - Re_bf Re_ff^-1 Re_fb, in the bound
        // block of T, whose free block's diagonal is at the target.
        const double target = bound_shift * scale;
        const Block Rfb = free.asDiagonal() * Re * bound.asDiagonal();
        Block T = bound.asDiagonal() * Re * bound.asDiagonal();
        T.noalias() -= Rfb.transpose() * llt.solve(Rfb);
        T.diagonal() += target * free;
        const Eigen::SelfAdjointEigenSolver<Block> es(T, Eigen::EigenvaluesOnly);
        if (es.info() != Eigen::Success) return -1;
        const double shift = target - es.eigenvalues().minCoeff();
        if (shift > 0.0) added.diagonal() = shift * bound;
      }
      if (!added.isZero(0.0)) {
        quad[k].R += added;
        Re += added;
        ++changed;
      }
      if (k == 0) break;
      Matrix<NU, NX> L = quad[k].S;
      L.noalias() += BtP.lazyProduct(A[k]);
      const Eigen::LLT<Block> re(Re);
      if (re.info() != Eigen::Success) return -1;
      const Matrix<NU, NX> ReinvL = re.solve(L);
      const StateMat PrA = Pr.lazyProduct(A[k]);
      Pr = quad[k].Q;
      Pr.noalias() += A[k].transpose().lazyProduct(PrA);
      Pr.noalias() -= L.transpose().lazyProduct(ReinvL);
      Pr = 0.5 * (Pr + Pr.transpose());
    }
    return changed;
  }

 private:
  // condense(), part 1: Phi_k, abar_k (defect propagation) and the sensitivity blocks G_kj.
  void forward() {
    const int N = N_;
    x0_formed_ = form_initial_state_part;
    sensitivities_ = needs_sensitivities();
    for (int k = 0; k < N; ++k) kin_[k] = static_cast<char>(exploit_structure ? form_of(A[k]) : kDense);
    set_identity(Phi_[0]);
    phi_kin_[0] = exploit_structure && kMaybeKinematic ? kDiagonalZ : kDense;
    abar_[0].setZero();
    for (int k = 0; k < N; ++k) {
      if (x0_formed_) {
        if (kin_[k] && phi_kin_[k]) {
          phi_kin_[k + 1] = static_cast<char>(kinematic_product(A[k], kin_[k], Phi_[k], phi_kin_[k], Phi_[k + 1]));
        } else {
          mul_a(A[k], kin_[k], Phi_[k], Phi_[k + 1]);
          phi_kin_[k + 1] = static_cast<char>(exploit_structure ? form_of(Phi_[k + 1]) : kDense);
        }
      }
      mul_a(A[k], kin_[k], abar_[k], abar_[k + 1]);
      abar_[k + 1] += d[k];
      if (!sensitivities_) continue;
      Gt(k + 1, k) = B[k].transpose();
      for (int j = 0; j < k; ++j) times_at(Gt(k, j), A[k], kin_[k], Gt(k + 1, j));
    }
  }

  // condense(), part 2: what depends on the node models, from the sensitivities of part 1.
  void quadratic_part() {
    const int N = N_;
    // Cost-to-go recursion: M_k, the diagonal blocks, then H_kj = M_k G_kj below them. Only H
    // and F need it; the factor has its own recursion (factor_hessian), and Fhat gives F.
    f_formed_ = form_hessian && x0_formed_;
    P_ = quad[N].Q;
    for (int k = N - 1; k >= 0 && form_hessian; --k) {
      if constexpr (kMaybeKinematic) {
        if (kin_[k]) {
          // P is symmetric here: B' P as a 4 x 9 product (its columns vectorise, those of the
          // 9 x 4 P B do not), H_kk = R_k + (B'P) B_k, M_k = S_k + (B'P) A_k, and
          // P_k = Q_k + A_k' (P A_k) on its upper blocks.
          Bt_ = B[k].transpose();
          BtP_.noalias() = Bt_.lazyProduct(P_);
          Hb_ = quad[k].R;
          Hb_.noalias() += BtP_.lazyProduct(B[k]);
          H.block<NU, NU>(NU * k, NU * k) = 0.5 * (Hb_ + Hb_.transpose());
          times_a(BtP_, A[k], kin_[k], M_[k]);
          M_[k] += quad[k].S;
          if (k > 0) {
            times_a(P_, A[k], kin_[k], PA_);
            cost_to_go_kinematic(A[k], kin_[k], quad[k].Q, PA_, P_);
          }
          continue;
        }
      }
      PB_.noalias() = P_.lazyProduct(B[k]);
      Hb_ = quad[k].R;
      Hb_.noalias() += B[k].transpose().lazyProduct(PB_);
      H.block<NU, NU>(NU * k, NU * k) = 0.5 * (Hb_ + Hb_.transpose());
      PA_.noalias() = P_.lazyProduct(A[k]);
      M_[k] = quad[k].S;
      M_[k].noalias() += B[k].transpose().lazyProduct(PA_);
      if (k > 0) {
        P_ = quad[k].Q;
        P_.noalias() += A[k].transpose().lazyProduct(PA_);
      }
    }
    if (form_hessian) {
      for (int k = 1; k < N; ++k) {
        for (int j = 0; j < k; ++j) {
          Hb_.noalias() = M_[k].lazyProduct(Gt(k, j).transpose());
          H.block<NU, NU>(NU * k, NU * j) = Hb_;
          H.block<NU, NU>(NU * j, NU * k) = Hb_.transpose();
        }
      }
      for (int i = 0; i < nU_; ++i) H(i, i) += levenberg_marquardt;
    }
    factor_ok_ = false;
    if (form_factor) factor_hessian();
    stagewise_ok_ = false;
    if (form_stagewise) factor_stagewise();
    if (sensitivities_) gradient_part();
    slack_part();
  }

  // quadratic_part(): the condensed gradient g0 and its x0 part F.
  void gradient_part() {
    const int N = N_;
    // Gradient and its x0 part: nu_k = Q_k c_k + q_k + A_k' nu_{k+1} with c_k = abar_k (+ Phi_k dx0).
    lam_[N].noalias() = quad[N].Q.lazyProduct(abar_[N]);
    lam_[N] += quad[N].q;
    for (int k = N - 1; k >= 0; --k) {
      auto gk = g0.segment<NU>(NU * k);
      gk = quad[k].r;
      gk.noalias() += quad[k].S.lazyProduct(abar_[k]);
      gk.noalias() += B[k].transpose().lazyProduct(lam_[k + 1]);
      if (f_formed_) times_phi(M_[k], k, F.block<NU, NX>(NU * k, 0));
      if (k > 0) {
        lam_[k].noalias() = quad[k].Q.lazyProduct(abar_[k]);
        lam_[k] += quad[k].q;
        if (kin_[k]) {  // A_k' lam = (lam' A_k)', by the double-integrator form
          const Matrix<1, NX> lt = lam_[k + 1].transpose();
          Matrix<1, NX> ltA;
          times_a(lt, A[k], kin_[k], ltA);
          lam_[k] += ltA.transpose();
        } else {
          lam_[k].noalias() += A[k].transpose().lazyProduct(lam_[k + 1]);
        }
      }
    }
  }

  // quadratic_part(): the slacks in use, their columns in H (or U), g0 and ghat0.
  void slack_part() {
    // Slacks in use, compacted after the inputs: 1/2 (2 rho2) s^2 + rho1 s.
    n_active_ = nU_;
    for (int s = 0; s < NS; ++s) slack_col_[s] = slack_used[s] ? n_active_++ - nU_ : -1;
    if (form_hessian) {
      H.bottomRows<NS>().setZero();
      H.rightCols<NS>().setZero();
    }
    g0.tail<NS>().setZero();
    // U's slack block is diagonal (its other entries stay zero from the constructor on).
    if (form_factor)
      for (int c = nU_; c < n_; ++c) U(c, c) = udinv_[c] = 1.0;
    for (int s = 0; s < NS; ++s) {
      if (slack_col_[s] < 0) continue;
      const int c = nU_ + slack_col_[s];
      const double h = 2.0 * slack_l2[s];
      if (form_hessian) H(c, c) = h;
      if (form_factor) {
        U(c, c) = h > 0.0 ? std::sqrt(h) : (std::isnan(h) ? h : 0.0);
        udinv_[c] = 1.0 / U(c, c);
      }
      g0[c] = slack_l1[s];
    }
    if (form_hessian)
      for (int c = n_active_; c < n_; ++c) H(c, c) = 1.0;
    if (f_formed_) F.bottomRows<NS>().setZero();
    if (form_factor) {
      // U's slack columns are zero above the diagonal, so the leading part of ghat0 is also
      // that of the QP on the variables in use.
      ghat0 = g0;
      if (factor_ok_)
        upper_triangular::solve_in_place(U, udinv_, ghat0);
      else
        ghat0.setConstant(std::numeric_limits<double>::quiet_NaN());
    }
  }

  // condense(), part 3: the path and rate rows (the slacks' columns from part 2).
  template <class InputSeq>
  void row_part(const InputSeq& u) {
    const int N = N_;
    // Path rows: lower - g - J abar_k <= J G_k U (+- s) <= upper - g - J abar_k, E = J Phi_k.
    // Every row written below is written in full; rows [m_used_, dirty_rows_) of the last
    // call are cleared at the end, those beyond are clear already (no full-matrix clearing).
    m_used_ = 0;
    for (int k = 1; k <= N; ++k) {
      const Rows& R = rows[k];
      for (int r = 0; r < R.count; ++r) {
        const bool two_sided = R.lower[r] > -kInf && R.upper[r] < kInf;
        const int s = R.slack[r] >= 0 ? slack_col_[R.slack[r]] : -1;
        const int copies = (s >= 0 && two_sided) ? 2 : 1;
        const int extent = exploit_structure ? leading_extent(R.J, r) : NX;
        for (int c = 0; c < copies; ++c) {
          const int row = m_used_++;
          bool has_lo = R.lower[r] > -kInf, has_hi = R.upper[r] < kInf;
          double coef = 0.0;
          if (s >= 0) {
            // soft: lower <= row + s (copy 0) and row - s <= upper (copy 1 of two-sided rows).
            const bool lower_side = two_sided ? c == 0 : R.lower[r] > -kInf;
            coef = lower_side ? 1.0 : -1.0;
            if (lower_side) has_hi = false;
            else has_lo = false;
          }
          // (A NaN g makes a present side NaN: the QP refuses it.)
          const double lo = has_lo ? R.lower[r] - R.g[r] : -kInf;
          const double hi = has_hi ? R.upper[r] - R.g[r] : kInf;
          row_node_[row] = k;
          row_index_[row] = r;
          row_slack_[row] = s;
          row_coef_[row] = coef;
          row_stage_[row] = k;
          row_lo_[row] = lo;
          row_hi_[row] = hi;
          if (!form_rows) continue;
          if (c == 0) {
            path_row_products(R.J, r, extent, k, row);
          } else {  // the second copy of a two-sided row: the same coefficients
            C.row(row).head(NU * k) = C.row(row - 1).head(NU * k);
            if (x0_formed_) E.row(row) = E.row(row - 1);
          }
          C.row(row).tail(n_ - NU * k).setZero();  // later inputs and the slacks
          if (s >= 0) C(row, nU_ + s) = coef;
          // The dense QP's rows act on the inputs alone: the free response J abar_k moves
          // into their bounds.
          const double base = R.g[r] + R.J.row(r).dot(abar_[k]);
          cl0[row] = has_lo ? R.lower[r] - base : -kInf;
          cu0[row] = has_hi ? R.upper[r] - base : kInf;
        }
      }
    }
    // Input-rate rows: -du - (u_k - u_{k-1}) <= du_k - du_{k-1} <= du - (u_k - u_{k-1}).
    for (int k = 1; k < N; ++k) {
      for (int i = 0; i < NU; ++i) {
        if (du_max[i] >= kInf) continue;
        const int row = m_used_++;
        const double diff = u[k][i] - u[k - 1][i];
        row_node_[row] = -1;
        row_index_[row] = i;
        row_slack_[row] = -1;
        row_coef_[row] = 0.0;
        row_stage_[row] = k;  // du_k - du_{k-1}
        row_lo_[row] = -du_max[i] - diff;
        row_hi_[row] = du_max[i] - diff;
        if (!form_rows) continue;
        C.row(row).setZero();
        C(row, NU * k + i) = 1.0;
        C(row, NU * (k - 1) + i) = -1.0;
        E.row(row).setZero();
        cl0[row] = row_lo_[row];
        cu0[row] = row_hi_[row];
      }
    }
    for (int row = m_used_; row < dirty_rows_ && form_rows; ++row) {
      C.row(row).setZero();
      E.row(row).setZero();
      cl0[row] = -kInf;
      cu0[row] = kInf;
    }
    dirty_rows_ = m_used_;
  }

 public:
  /// g = g0 + F dx0 and the row bounds for this dx0 (into preallocated vectors).
  /// Without H (form_factor alone) g = g0 + U (Fhat dx0); NaN after a factor that failed.
  void feedback_vectors(const Vector<NX>& dx0, Eigen::VectorXd& g, Eigen::VectorXd& cl, Eigen::VectorXd& cu) {
    g = g0;
    if (!x0_formed_) {
      if (!dx0.isZero(0.0)) g.setConstant(std::numeric_limits<double>::quiet_NaN());
    } else if (f_formed_) {
      g.noalias() += F * dx0;
    } else if (factor_ok_) {
      fhat_dx_.noalias() = Fhat * dx0;
      g.noalias() += U.template triangularView<Eigen::Upper>() * fhat_dx_;
    } else {
      g.setConstant(std::numeric_limits<double>::quiet_NaN());
    }
    row_bounds(dx0, cl, cu);
  }

  /// The same with the gradient in the factor's coordinates: ghat = U^-1 g = ghat0 + Fhat dx0
  /// (form_factor; for DenseQp::solve_factored), without a product with U.
  void feedback_vectors_factored(const Vector<NX>& dx0, Eigen::VectorXd& ghat, Eigen::VectorXd& cl,
                                 Eigen::VectorXd& cu) const {
    ghat = ghat0;
    if (!x0_formed_) {
      if (!dx0.isZero(0.0)) ghat.setConstant(std::numeric_limits<double>::quiet_NaN());
    } else {
      ghat.noalias() += Fhat * dx0;
    }
    row_bounds(dx0, cl, cu);
  }

  /// cl = cl0 - E dx0, cu = cu0 - E dx0 on the rows in use (absent sides stay absent).
  void row_bounds(const Vector<NX>& dx0, Eigen::VectorXd& cl, Eigen::VectorXd& cu) const {
    cl = cl0;
    cu = cu0;
    if (!x0_formed_) {  // E not formed: only dx0 = 0 is answerable
      if (!dx0.isZero(0.0)) {
        cl.head(m_used_).setConstant(std::numeric_limits<double>::quiet_NaN());
        cu.head(m_used_).setConstant(std::numeric_limits<double>::quiet_NaN());
      }
      return;
    }
    for (int row = 0; row < m_used_; ++row) {
      const double e = E.row(row).dot(dx0);
      if (cl[row] > -kInf) cl[row] -= e;
      if (cu[row] < kInf) cu[row] -= e;
    }
  }

  /// State steps from the input steps: dx_0 = dx0, dx_{k+1} = A_k dx_k + B_k du_k + d_k
  /// (with the structure the last condense() found in A_k: A must not have changed since).
  template <class StepSeq>
  void expand(const Vector<NX>& dx0, const Eigen::VectorXd& z, StepSeq& dx) const {
    dx[0] = dx0;
    for (int k = 0; k < N_; ++k) {
      mul_a(A[k], kin_[k], dx[k], dx[k + 1]);
      dx[k + 1].noalias() += B[k].lazyProduct(z.template segment<NU>(NU * k));
      dx[k + 1] += d[k];
    }
  }

  /// out = g0 + C' y on the leading num_active_variables() entries, for the QP that condense()
  /// would form now from the inputs (A, B, d, quad, rows, slacks), without forming it: y are
  /// multipliers of the rows of the last condense(), whose layout the rows must still have
  /// (the same row count per node; the same soft rows and slacks in use). O(N) instead of
  /// condensing's O(N^2): the input entries by the adjoint recursion of the gradient with the
  /// rows' J' y added node by node, nu_k = Q_k abar_k + q_k + J_k' y_k + A_k' nu_{k+1},
  /// (g0 + C' y)_k = r_k + S_k abar_k + B_k' nu_{k+1}; the slack columns and the rate rows,
  /// whose coefficients do not depend on the linearisation, from the last C. A row of y whose
  /// node has fewer rows now makes out +inf. For a convergence test at a new linearisation
  /// (SqpSolver::solve condenses only if it fails). Needs no condensed matrix (the stage-wise
  /// path's stationarity). Allocation-free; out sized by the caller (at least
  /// num_active_variables()).
  void multiplier_gradient(const Eigen::VectorXd& y, Eigen::VectorXd& out) {
    const int N = N_, na = n_active_, ns = na - nU_;
    auto res = out.head(na);
    res.setZero();
    for (auto& yk : adj_y_) yk.fill(0.0);
    for (int row = 0; row < m_used_; ++row) {
      const double yr = y[row];
      if (yr == 0.0) continue;
      if (const int k = row_node_[row]; k < 0) {  // a rate row: du_k - du_{k-1}
        const int st = row_stage_[row], i = row_index_[row];
        res[NU * st + i] += yr;
        res[NU * (st - 1) + i] -= yr;
      } else if (const int r = row_index_[row]; r < rows[k].count) {
        adj_y_[k][r] += yr;  // both copies of a soft two-sided row
        if (const int sc = row_slack_[row]; sc >= 0 && ns > 0) res[nU_ + sc] += yr * row_coef_[row];
      } else {
        res.setConstant(kInf);
        return;
      }
    }
    for (int s = 0; s < NS; ++s)
      if (slack_col_[s] >= 0) res[nU_ + slack_col_[s]] += slack_l1[s];
    adj_abar_[0].setZero();
    for (int k = 0; k < N; ++k) {
      adj_abar_[k + 1].noalias() = A[k].lazyProduct(adj_abar_[k]);
      adj_abar_[k + 1] += d[k];
    }
    const auto add_rows = [&](int k, Vector<NX>& nu) {
      const Rows& R = rows[k];
      for (int r = 0; r < R.count; ++r)
        if (adj_y_[k][r] != 0.0) nu.noalias() += adj_y_[k][r] * R.J.row(r).transpose();
    };
    Vector<NX> nu = quad[N].q;
    nu.noalias() += quad[N].Q.lazyProduct(adj_abar_[N]);
    add_rows(N, nu);
    for (int k = N - 1; k >= 0; --k) {
      auto gk = res.template segment<NU>(NU * k);
      gk += quad[k].r;
      gk.noalias() += quad[k].S.lazyProduct(adj_abar_[k]);
      gk.noalias() += B[k].transpose().lazyProduct(nu);
      if (k == 0) break;
      Vector<NX> next = quad[k].q;
      next.noalias() += quad[k].Q.lazyProduct(adj_abar_[k]);
      next.noalias() += A[k].transpose().lazyProduct(nu);
      add_rows(k, next);
      nu = next;
    }
  }

  /// Node and row of a dense row (node -1 for rate rows, whose index is the input's).
  [[nodiscard]] int row_node(int row) const { return row_node_[row]; }
  [[nodiscard]] int row_index(int row) const { return row_index_[row]; }
  /// The row in the stage-wise form (form_rows or not): a path row reads J_r dx_k + coefficient
  /// s_column in [lower, upper] (column -1 for a hard row, coefficient 0), with dx_k the whole
  /// state step; a rate row du_k - du_{k-1} in [lower, upper], k its stage. Absent sides +-inf.
  [[nodiscard]] int row_slack_column(int row) const { return row_slack_[row]; }
  [[nodiscard]] double row_coefficient(int row) const { return row_coef_[row]; }
  [[nodiscard]] int row_stage(int row) const { return row_stage_[row]; }
  [[nodiscard]] double row_lower(int row) const { return row_lo_[row]; }
  [[nodiscard]] double row_upper(int row) const { return row_hi_[row]; }

  /// form_stagewise: the last condense() (or recondense_quadratic()) factorised every stage.
  [[nodiscard]] bool stagewise_ok() const noexcept { return stagewise_ok_; }
  /// Relative pivot floor of factor_stagewise() (DenseQpSettings::pivot_tolerance's role).
  double stagewise_pivot_tolerance = 1e-12;

  /// After a condense() with form_stagewise and stagewise_ok(): the minimiser of the LQ problem
  ///   sum_{k<N} 1/2 [x;u]' [Q_k S_k'; S_k R_k] [x;u] + qlin_k' x + rlin_k' u + 1/2 x_N' Q_N x_N + qlin_N' x_N
  ///   s.t. x_{k+1} = A_k x_k + B_k u_k (+ d_k), x_0 = x0 (0 without `affine`),
  /// with quad's matrices (levenberg_marquardt on R) and the caller's linear terms, by one sweep
  /// back and one forward: O(N). qlin_k and rlin_k must be zero for k > top; the sweep back
  /// starts at min(top, N - 1) (a normal of one stage costs about half a sweep back); affine
  /// needs top = N. x: N + 1 states, u: N inputs. Allocation-free.
  template <class XSeq, class USeq>
  void stagewise_solve(const std::vector<Vector<NX>>& qlin, const std::vector<Vector<NU>>& rlin, int top,
                       bool affine, const Vector<NX>& x0, XSeq& x, USeq& u) {
    const int N = N_;
    if (affine) top = N;
    Vector<NX> p = top >= N ? qlin[N] : Vector<NX>::Zero();
    for (int k = N - 1; k > top; --k) ws_[k].setZero();
    for (int k = std::min(top, N - 1); k >= 0; --k) {
      Vector<NX> pc = p;  // P_{k+1} c_k + p_{k+1}
      if (affine) pc.noalias() += Pn_[k].lazyProduct(d[k]);
      Vector<NU> l = rlin[k];
      l.noalias() += B[k].transpose().lazyProduct(pc);
      // w_k = Ur_k^-1 l (back substitution)
      const Matrix<NU, NU>& Ur = Urs_[k];
      Vector<NU>& w = ws_[k];
      for (int j = NU - 1; j >= 0; --j) {
        double v = l[j];
        for (int i = j + 1; i < NU; ++i) v -= Ur(j, i) * w[i];
        w[j] = v * dinvs_[k][j];
      }
      if (k == 0) break;
      p = qlin[k];
      if (kin_[k]) {
        const Matrix<1, NX> pt = pc.transpose();
        Matrix<1, NX> ptA;
        times_a(pt, A[k], kin_[k], ptA);
        p += ptA.transpose();
      } else {
        p.noalias() += A[k].transpose().lazyProduct(pc);
      }
      p.noalias() -= Wr_[k].transpose().lazyProduct(w);
    }
    if (affine) x[0] = x0;
    else x[0].setZero();
    for (int k = 0; k < N; ++k) {
      Vector<NU> v = ws_[k];
      v.noalias() += Wr_[k].lazyProduct(x[k]);
      // u_k = -Ur_k^-T v (forward substitution with Ur_k')
      const Matrix<NU, NU>& Ur = Urs_[k];
      Vector<NU> uk;
      for (int j = 0; j < NU; ++j) {
        double t = v[j];
        for (int i = 0; i < j; ++i) t -= Ur(i, j) * uk[i];
        uk[j] = t * dinvs_[k][j];
      }
      u[k] = -uk;
      mul_a(A[k], kin_[k], x[k], x[k + 1]);
      x[k + 1].noalias() += B[k].lazyProduct(u[k]);
      if (affine) x[k + 1] += d[k];
    }
  }

 private:
  // condense() with a formed H or U still empty (fit_storage() not called, or a flag switched
  // on after it): sized once here, zero below U's diagonal as the recursion expects.
  void size_formed() {
    if (form_hessian && H.rows() != n_) H.setZero(n_, n_);
    if (form_factor && U.rows() != n_) U.setZero(n_, n_);
    if (form_rows && C.rows() != m_) {
      C.setZero(m_, n_);
      E.setZero(m_, NX);
      dirty_rows_ = m_;
    }
    if (needs_sensitivities()) G_.resize(static_cast<std::size_t>(N_) * N_);
    if (form_stagewise && static_cast<int>(Pn_.size()) != N_) {
      Urs_.assign(N_, Matrix<NU, NU>::Zero());
      dinvs_.assign(N_, Vector<NU>::Zero());
      ws_.assign(N_, Vector<NU>::Zero());
      Pn_.assign(N_, StateMat::Zero());
    }
  }
  [[nodiscard]] bool needs_sensitivities() const noexcept { return form_hessian || form_factor || form_rows; }
  [[nodiscard]] bool needs_sizing() const noexcept {
    return (form_hessian && H.rows() != n_) || (form_factor && U.rows() != n_) || (form_rows && C.rows() != m_) ||
           (needs_sensitivities() && static_cast<int>(G_.size()) != N_ * N_) ||
           (form_stagewise && static_cast<int>(Pn_.size()) != N_);
  }

  // G_kj is kept transposed (NU x NX): its columns are NU-vectors, which vectorise in every
  // product below (the NX = 9 rows of G_kj do not, two doubles at a time).
  Matrix<NU, NX>& Gt(int k, int j) { return G_[static_cast<std::size_t>(k - 1) * N_ + j]; }
  const Matrix<NU, NX>& Gt(int k, int j) const { return G_[static_cast<std::size_t>(k - 1) * N_ + j]; }

  /// out = Y A' (out must not be Y): G'_{k+1,j} = G'_kj A_k'. For a kinematic A, with
  /// A' = [I 0 0; diag(a) I 0; X' Y' Z']: out_pv = Y_pv + Y_o [X; Y]' (+ Y_v diag(a) on p),
  /// out_o = Y_o Z' (a column scaling for a diagonal Z).
  static void times_at(const Matrix<NU, NX>& Y, const StateMat& Ak, int form, Matrix<NU, NX>& out) {
    if constexpr (kMaybeKinematic) {
      if (form != kDense) {
        const auto Yo = Y.template rightCols<kO>();
        out.template leftCols<6>() = Y.template leftCols<6>();
        out.template leftCols<3>() += Y.template middleCols<3>(3) * Ak.template block<3, 3>(0, 3).diagonal().asDiagonal();
        out.template leftCols<6>().noalias() += Yo.lazyProduct(Ak.template block<6, kO>(0, 6).transpose());
        if (form == kDiagonalZ)
          out.template rightCols<kO>() = Yo * Ak.template block<kO, kO>(6, 6).diagonal().asDiagonal();
        else
          out.template rightCols<kO>().noalias() = Yo.lazyProduct(Ak.template block<kO, kO>(6, 6).transpose());
        return;
      }
    }
    out.noalias() = Y.lazyProduct(Ak.transpose());
  }

  // ---- the double-integrator structure  A = [I diag(a) X; 0 I Y; 0 0 Z]  (blocks 3, 3, NX - 6)
  static constexpr bool kMaybeKinematic = NX > 6;
  static constexpr int kO = kMaybeKinematic ? NX - 6 : 1;  // the other states (1: unused)
  /// The forms kin_ and phi_kin_ record: dense; kinematic; kinematic with a diagonal Z (the
  /// other states decoupled from each other, as the quadrotor's first-order attitude is),
  /// whose products with Z are diagonal scalings.
  static constexpr int kDense = 0, kKinematic = 1, kDiagonalZ = 2;

  /// The form of A: kDiagonalZ when it is kinematic and Z's off-diagonal entries are exact zeros.
  static int form_of(const StateMat& Ak) {
    if (!is_kinematic(Ak)) return kDense;
    if constexpr (kMaybeKinematic) {
      Matrix<kO, kO> Zoff = Ak.template bottomRightCorner<kO, kO>();
      Zoff.diagonal().setZero();
      if (Zoff.cwiseAbs().sum() == 0.0) return kDiagonalZ;  // NaN or inf off the diagonal: not
    }
    return kKinematic;
  }

  /// A has the form exactly: unit and zero entries in the position and velocity columns, and
  /// finite a (an infinite a would make the dense product's 0 * a a NaN).
  static bool is_kinematic(const StateMat& Ak) {
    if constexpr (!kMaybeKinematic) {
      (void)Ak;
      return false;
    } else {
      // Branch-free over the 6 columns: their difference from [I diag(a); 0 I; 0 0] is zero
      // exactly when its sum of magnitudes is (a NaN or inf entry makes the sum NaN or inf).
      Matrix<NX, 6> D = Ak.template leftCols<6>();
      if (!D.template block<3, 3>(0, 3).diagonal().allFinite()) return false;
      D.template block<3, 3>(0, 3).diagonal().setZero();
      D.diagonal().array() -= 1.0;  // (i, i), i < 6: both identity blocks
      return D.cwiseAbs().sum() == 0.0;
    }
  }

  /// out = A X (out must not be X).
  template <int C>
  static void mul_a(const StateMat& Ak, int form, const Matrix<NX, C>& X, Matrix<NX, C>& out) {
    if constexpr (kMaybeKinematic) {
      if (form != kDense) {
        // Rows p and v together (six rows vectorise better than two blocks of three).
        const auto Xo = X.template bottomRows<kO>();
        out.template topRows<6>() = X.template topRows<6>();
        out.template topRows<3>() += Ak.template block<3, 3>(0, 3).diagonal().asDiagonal() * X.template middleRows<3>(3);
        out.template topRows<6>().noalias() += Ak.template block<6, kO>(0, 6).lazyProduct(Xo);
        if (form == kDiagonalZ)
          out.template bottomRows<kO>() = Ak.template block<kO, kO>(6, 6).diagonal().asDiagonal() * Xo;
        else
          out.template bottomRows<kO>().noalias() = Ak.template block<kO, kO>(6, 6).lazyProduct(Xo);
        return;
      }
    }
    out.noalias() = Ak.lazyProduct(X);
  }

  /// out = A X for a kinematic A and a kinematic X (out must not be X), as Phi_{k+1} = A_k Phi_k:
  /// with X = [I diag(b) X_p; 0 I X_v; 0 0 X_o], out = [I diag(a + b) X_p + diag(a) X_v + A_po X_o;
  /// 0 I X_v + A_vo X_o; 0 0 Z X_o], so only the last NX - 6 columns take products (mul_a's
  /// products with X's last rows run over all NX columns, six of them zero). The same numbers
  /// as mul_a's where they are finite. With a diagonal X_o (form_x kDiagonalZ) A_o X_o is a
  /// column scaling, and Z X_o, for a diagonal Z too, diagonal. Returns out's form: kDense when
  /// a + b is not finite, kDiagonalZ when both factors have a diagonal Z, else kKinematic.
  static int kinematic_product(const StateMat& Ak, int form_a, const StateMat& X, int form_x, StateMat& out) {
    if constexpr (kMaybeKinematic) {
      const Vector<3> ab = Ak.template block<3, 3>(0, 3).diagonal() + X.template block<3, 3>(0, 3).diagonal();
      out.template leftCols<6>().setIdentity();
      out.template block<3, 3>(0, 3).diagonal() = ab;
      const auto Xo = X.template bottomRightCorner<kO, kO>();
      auto out_pv = out.template topRightCorner<6, kO>();
      out_pv = X.template topRightCorner<6, kO>();
      out_pv.template topRows<3>() += Ak.template block<3, 3>(0, 3).diagonal().asDiagonal() * X.template block<3, kO>(3, 6);
      auto out_o = out.template bottomRightCorner<kO, kO>();
      const auto Zk = Ak.template bottomRightCorner<kO, kO>();
      if (form_x == kDiagonalZ) {
        out_pv += Ak.template topRightCorner<6, kO>() * Xo.diagonal().asDiagonal();
        if (form_a == kDiagonalZ) {
          out_o.setZero();
          out_o.diagonal() = Zk.diagonal().cwiseProduct(Xo.diagonal());
        } else {
          out_o = Zk * Xo.diagonal().asDiagonal();
        }
      } else {
        out_pv.noalias() += Ak.template topRightCorner<6, kO>().lazyProduct(Xo);
        out_o.noalias() = Zk.lazyProduct(Xo);
      }
      if (!ab.allFinite()) return kDense;
      return form_a == kDiagonalZ && form_x == kDiagonalZ ? kDiagonalZ : kKinematic;
    } else {
      (void)Ak;
      (void)form_a;
      (void)X;
      (void)form_x;
      (void)out;
      return kDense;
    }
  }

  /// out = Y A for a kinematic A of the given form (out must not be Y).
  template <int R>
  static void times_a(const Matrix<R, NX>& Y, const StateMat& Ak, int form, Matrix<R, NX>& out) {
    if constexpr (kMaybeKinematic) {
      const auto Yp = Y.template leftCols<3>();
      const auto Yv = Y.template middleCols<3>(3);
      out.template leftCols<3>() = Yp;
      out.template middleCols<3>(3) = Yv;
      out.template middleCols<3>(3) += Yp * Ak.template block<3, 3>(0, 3).diagonal().asDiagonal();
      out.template rightCols<kO>().noalias() = Y.template leftCols<6>().lazyProduct(Ak.template block<6, kO>(0, 6));
      if (form == kDiagonalZ)
        out.template rightCols<kO>() += Y.template rightCols<kO>() * Ak.template block<kO, kO>(6, 6).diagonal().asDiagonal();
      else
        out.template rightCols<kO>().noalias() += Y.template rightCols<kO>().lazyProduct(Ak.template block<kO, kO>(6, 6));
    } else {
      (void)form;
      out.noalias() = Y.lazyProduct(Ak);
    }
  }

  /// out = Q + A' T (- W' W when W is given) with T = P A for a kinematic Ak and a symmetric P,
  /// on the upper blocks of the 3 x 3 block partition; the lower ones are their transposes (out
  /// is symmetric): the Riccati recursion's W' W costs two thirds of the full product.
  static void cost_to_go_kinematic(const StateMat& Ak, int form, const StateMat& Q, const StateMat& T, StateMat& out,
                                   const Matrix<NU, NX>* W = nullptr) {
    if constexpr (kMaybeKinematic) {
      const auto a = Ak.template block<3, 3>(0, 3).diagonal().asDiagonal();
      // rows p of A' T are those of T
      out.template topRows<3>() = Q.template topRows<3>() + T.template topRows<3>();
      // rows v: diag(a) T_p + T_v, on the blocks vv and vo
      out.template block<3, NX - 3>(3, 3) = Q.template block<3, NX - 3>(3, 3) + T.template block<3, NX - 3>(3, 3);
      out.template block<3, NX - 3>(3, 3) += a * T.template block<3, NX - 3>(0, 3);
      // block oo: X' T_po + Y' T_vo + Z' T_oo
      auto Poo = out.template block<kO, kO>(6, 6);
      Poo = Q.template block<kO, kO>(6, 6);
      Poo.noalias() += Ak.template block<6, kO>(0, 6).transpose().lazyProduct(T.template block<6, kO>(0, 6));
      if (form == kDiagonalZ)
        Poo += Ak.template block<kO, kO>(6, 6).diagonal().asDiagonal() * T.template block<kO, kO>(6, 6);
      else
        Poo.noalias() += Ak.template block<kO, kO>(6, 6).transpose().lazyProduct(T.template block<kO, kO>(6, 6));
      if (W) {  // the same upper blocks of W' W: rows p, rows v from column 3, block oo
        out.template topRows<3>().noalias() -= W->template leftCols<3>().transpose().lazyProduct(*W);
        out.template block<3, NX - 3>(3, 3).noalias() -=
            W->template middleCols<3>(3).transpose().lazyProduct(W->template rightCols<NX - 3>());
        Poo.noalias() -= W->template rightCols<kO>().transpose().lazyProduct(W->template rightCols<kO>());
      }
      out.template block<3, 3>(3, 0) = out.template block<3, 3>(0, 3).transpose();
      out.template block<kO, 6>(6, 0) = out.template block<6, kO>(0, 6).transpose();
    } else {
      (void)Ak;
      (void)form;
      (void)Q;
      (void)T;
      (void)out;
      (void)W;
    }
  }

  /// Re = Ur Ur' with Ur upper triangular (the Cholesky factorisation from the last pivot),
  /// and dinv the reciprocals of Ur's diagonal; false, with the pivot as Ur's diagonal entry
  /// (0, or NaN), where Re is not positive definite. One division per pivot: they sit on the
  /// Riccati recursion's serial chain, where each costs its full latency.
  static bool reverse_cholesky(const Matrix<NU, NU>& Re, Matrix<NU, NU>& Ur, Vector<NU>& dinv) {
    Ur.setZero();
    for (int j = NU - 1; j >= 0; --j) {
      const double piv = Re(j, j) - Ur.row(j).tail(NU - 1 - j).squaredNorm();
      if (!(piv > 0.0)) {
        Ur(j, j) = std::isnan(piv) ? piv : 0.0;
        return false;
      }
      const double ujj = std::sqrt(piv);
      const double inv = 1.0 / ujj;
      Ur(j, j) = ujj;
      dinv[j] = inv;
      for (int i = 0; i < j; ++i)
        Ur(i, j) = (Re(i, j) - Ur.row(i).tail(NU - 1 - j).dot(Ur.row(j).tail(NU - 1 - j))) * inv;
    }
    return true;
  }

  /// X = U^-1 for an upper triangular U given with the reciprocals of its diagonal, dinv
  /// (non-zero; X upper triangular).
  static void invert_upper(const Matrix<NU, NU>& U, const Vector<NU>& dinv, Matrix<NU, NU>& X) {
    X.setZero();
    for (int j = 0; j < NU; ++j) {
      X(j, j) = dinv[j];
      for (int i = j - 1; i >= 0; --i) {
        double sum = 0.0;
        for (int l = i + 1; l <= j; ++l) sum += U(i, l) * X(l, j);
        X(i, j) = -sum * dinv[i];
      }
    }
  }

  /// One stage of the backward recursion (top of the file) on Pr_ = Pr_{k+1}: the pivot block
  /// Re_ = Ur Ur' with dinv = 1 / diag(Ur), W_k into Wr_[k], then Pr_ = Pr_k (k > 0). false
  /// (Ur's failing pivot 0 or NaN, nothing after it formed) where Re_ is not positive definite.
  bool riccati_stage(int k, Matrix<NU, NU>& Ur, Vector<NU>& dinv) {
    bool kin = false;
    if constexpr (kMaybeKinematic) kin = kin_[k] != 0;
    if (kin) {  // as in condense(): B'Pr, then times_a for L_k and for Pr A
      Bt_ = B[k].transpose();
      BtP_.noalias() = Bt_.lazyProduct(Pr_);
      Hb_ = quad[k].R;
      Hb_.noalias() += BtP_.lazyProduct(B[k]);
      times_a(BtP_, A[k], kin_[k], Lt_);
    } else {
      PB_.noalias() = Pr_.lazyProduct(B[k]);
      Hb_ = quad[k].R;
      Hb_.noalias() += B[k].transpose().lazyProduct(PB_);
      PA_.noalias() = Pr_.lazyProduct(A[k]);
      Lt_.noalias() = B[k].transpose().lazyProduct(PA_);
    }
    Lt_ += quad[k].S;
    Re_ = 0.5 * (Hb_ + Hb_.transpose());
    Re_.diagonal().array() += levenberg_marquardt;
    if (!reverse_cholesky(Re_, Ur, dinv)) return false;
    invert_upper(Ur, dinv, Uinv_);
    Wr_[k].noalias() = Uinv_.lazyProduct(Lt_);  // W_k = Ur^-1 L_k
    if (k > 0) {
      if (kin) {
        times_a(Pr_, A[k], kin_[k], PA_);
        cost_to_go_kinematic(A[k], kin_[k], quad[k].Q, PA_, Pr_, &Wr_[k]);
      } else {
        Pr_ = quad[k].Q;
        Pr_.noalias() += A[k].transpose().lazyProduct(PA_);
        Pr_.noalias() -= Wr_[k].transpose().lazyProduct(Wr_[k]);
      }
    }
    return true;
  }

  /// U from the Riccati recursion (top of the file); uses Gt and the scratch of condense().
  void factor_hessian() {
    const int N = N_;
    factor_ok_ = true;
    Pr_ = quad[N].Q;
    for (int k = N - 1; k >= 0; --k) {
      const bool ok = riccati_stage(k, Ur_, dinv_);
      U.block<NU, NU>(NU * k, NU * k) = Ur_;
      udinv_.segment<NU>(NU * k) = dinv_;
      if (!ok) {
        factor_ok_ = false;
        return;
      }
      if (x0_formed_) times_phi(Wr_[k], k, Fhat.block<NU, NX>(NU * k, 0));
    }
    for (int k = 1; k < N; ++k)
      for (int j = 0; j < k; ++j) U.block<NU, NU>(NU * j, NU * k).noalias() = Gt(k, j).lazyProduct(Wr_[k].transpose());
  }

  /// The recursion kept stage by stage (form_stagewise): Ur_k, 1 / diag(Ur_k), W_k and P_{k+1}.
  /// Each pivot of Ur_k must also be at least stagewise_pivot_tolerance x max diag(Re_k), as
  /// DenseQp's Cholesky pivots are; else stagewise_ok() is false.
  void factor_stagewise() {
    stagewise_ok_ = true;
    Pr_ = quad[N_].Q;
    for (int k = N_ - 1; k >= 0; --k) {
      Pn_[k] = Pr_;
      Urs_[k].setZero();
      if (!riccati_stage(k, Urs_[k], dinvs_[k]) ||
          !(Urs_[k].diagonal().cwiseAbs2().minCoeff() >= stagewise_pivot_tolerance * Re_.diagonal().maxCoeff())) {
        stagewise_ok_ = false;
        return;
      }
    }
  }

  /// out = Y Phi_k, by the double-integrator form where Phi_k has it.
  template <class Out>
  void times_phi(const Matrix<NU, NX>& Y, int k, Out&& out) {
    if (phi_kin_[k]) {
      times_a(Y, Phi_[k], phi_kin_[k], Yphi_);
      out = Yphi_;
    } else {
      out.noalias() = Y.lazyProduct(Phi_[k]);
    }
  }

  /// 1 + the index of the last non-zero entry of row r of J (0 for a zero row), rounded up
  /// to 3, 6 or NX: the products below use only those leading columns.
  static int leading_extent(const Matrix<Rows::capacity, NX>& J, int r) {
    int e = NX;
    while (e > 0 && J(r, e - 1) == 0.0) --e;
    return e <= 3 ? 3 : (e <= 6 && NX > 6) ? 6 : NX;
  }

  /// Row `row` of C (input columns of nodes before k) and of E for path row r of node k.
  void path_row_products(const Matrix<Rows::capacity, NX>& J, int r, int extent, int k, int row) {
    if constexpr (NX > 6) {
      if (extent == 3) return leading_path_row_products<3>(J, r, k, row);
      if (extent == 6) return leading_path_row_products<6>(J, r, k, row);
    }
    (void)extent;
    leading_path_row_products<NX>(J, r, k, row);
  }

  /// The same on J's leading W columns only (the row is zero beyond them).
  template <int W>
  void leading_path_row_products(const Matrix<Rows::capacity, NX>& J, int r, int k, int row) {
    const Matrix<1, W> jr = J.template block<1, W>(r, 0);
    auto Crow = C.row(row);
    for (int j = 0; j < k; ++j) {
      const Vector<NU> v = Gt(k, j).template leftCols<W>().lazyProduct(jr.transpose());
      Crow.template segment<NU>(NU * j) = v.transpose();
    }
    if (x0_formed_) E.row(row).noalias() = jr.lazyProduct(Phi_[k].template topRows<W>());
  }

  int N_, nU_, n_, m_, m_used_ = 0, n_active_ = 0;
  int dirty_rows_ = 0;  // rows of C, E, cl0, cu0 from dirty_rows_ on are zero, zero, -inf, inf
  std::array<int, NS> slack_col_{};
  std::vector<StateMat> Phi_;
  std::vector<Vector<NX>> abar_, lam_;
  std::vector<Matrix<NU, NX>> G_;  // G_kj', see Gt()
  std::vector<Matrix<NU, NX>> M_;
  std::vector<Matrix<NU, NX>> Wr_;  // W_k of the Riccati recursion (form_factor)
  Matrix<NU, NU> Hb_, Re_, Ur_, Uinv_;
  Vector<NU> dinv_;  // 1 / diag(Ur_)
  Eigen::VectorXd udinv_;  // form_factor: 1 / diag(U), for ghat0's substitution
  Matrix<NU, NX> Lt_;
  StateMat P_, PA_, Pr_;
  bool factor_ok_ = false;
  bool stagewise_ok_ = false;
  bool sensitivities_ = true;  // the last condense() formed G_kj (needs_sensitivities())
  // form_stagewise: per stage Ur_k, 1 / diag(Ur_k), P_{k+1}; stagewise_solve()'s w_k.
  std::vector<Matrix<NU, NU>> Urs_;
  std::vector<Vector<NU>> dinvs_, ws_;
  std::vector<StateMat> Pn_;
  bool f_formed_ = false;  // the last condense() formed F (else feedback_vectors() uses Fhat)
  bool x0_formed_ = true;  // the last condense() formed Phi_k, F or Fhat, and E
  Eigen::VectorXd fhat_dx_;  // feedback_vectors() scratch: Fhat dx0
  InputMat PB_;
  Matrix<NU, NX> Bt_, BtP_, Yphi_;
  std::vector<char> kin_, phi_kin_;  // the forms of A_k, Phi_k (kDense, kKinematic, kDiagonalZ)
  Eigen::VectorXi row_node_, row_index_;
  // The row layout in the stage-wise form: a path row is J_r dx_k + coef s_col in [lo, hi]
  // (col -1: hard), a rate row du_k - du_{k-1} in [lo, hi] (its stage k, coef 0).
  Eigen::VectorXi row_slack_, row_stage_;
  Eigen::VectorXd row_coef_, row_lo_, row_hi_;
  // multiplier_gradient(): abar_k of the current inputs, and y gathered by node and path row.
  std::vector<Vector<NX>> adj_abar_;
  std::vector<std::array<double, Rows::capacity>> adj_y_;
};

}  // namespace sightline
