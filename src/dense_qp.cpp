// DenseQp's dual active-set method (solvers/dense_qp.hpp, docs/qp.md), compiled once in
// libsightline: the class is not a template, so every translation unit that included the solver
// used to parse and instantiate all of it. RtiSolver calls it a few times per QP, never per element.
#include "sightline/solvers/dense_qp.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace sightline {

QpStatus DenseQp::set_dimensions(int n, int m) {
  if (n < 1 || n > ncap_ || m < 0 || m > mcap_) return QpStatus::invalid_input;
  if (n == n_ && m == m_) return QpStatus::solved;
  for (int j = 0; j < q_; ++j) state_[act_idx_[j]] = 0;
  int q = 0;
  for (int j = 0; j < q_; ++j) {
    const int k = act_idx_[j];
    const int kn = k < n_ ? (k < n ? k : -1) : (k - n_ < m ? n + (k - n_) : -1);
    if (kn < 0) continue;
    act_idx_[q] = kn;
    act_side_[q] = act_side_[j];
    act_eq_[q] = act_eq_[j];
    u_[q] = u_[j];
    state_[kn] = act_side_[j];
    ++q;
  }
  q_ = q;
  n_ = n;
  m_ = m;
  update_max_iterations();
  matrix_status_ = QpStatus::invalid_input;
  borrowed_ = false;  // the matrices must be set again, borrowed or copied
  factor_is_given_ = false;
  matrices_changed();
  return QpStatus::solved;
}

QpStatus DenseQp::solve_with(const VecRef& g, bool factored, const VecRef& lb, const VecRef& ub, const VecRef& cl,
                             const VecRef& cu) {
  const auto t0 = clock_start();
  results_.iterations = 0;
  results_.active_set_changes = 0;
  results_.orthogonal_form = false;
  QpStatus status = load_vectors(g, factored, lb, ub, cl, cu);
  if (status == QpStatus::solved) {
    switch (settings_.warm_start) {
      case WarmStart::cold: clear_active(); break;
      case WarmStart::previous: break;  // the factorisation already holds the last active set
      case WarmStart::given:
        if (!factor_is_given_) factor_given();
        break;
    }
    status = run();
    if (results_.active_set_changes > 0) factor_is_given_ = false;
    extract_results(status);
  } else {
    results_.status = status;
    results_.z.setZero();
    results_.y_bound.setZero();
    results_.y_row.setZero();
    results_.active_set.setZero();
    results_.objective = std::numeric_limits<double>::quiet_NaN();
    results_.primal_residual = std::numeric_limits<double>::infinity();
    results_.dual_residual = std::numeric_limits<double>::infinity();
  }
  results_.solve_time_us = elapsed_us(t0);
  return status;
}

QpStatus DenseQp::set_warm_start(const IVecRef& active_set) {
  if (active_set.size() != ncap_ + mcap_) return QpStatus::invalid_input;
  for (Eigen::Index k = 0; k < active_set.size(); ++k)
    if (active_set[k] < -1 || active_set[k] > 1) return QpStatus::invalid_input;
  given_ = active_set;
  settings_.warm_start = WarmStart::given;
  factor_is_given_ = false;
  if (matrix_status_ == QpStatus::solved) factor_given();
  return QpStatus::solved;
}

QpStatus DenseQp::finish_preparation(QpStatus status, std::chrono::steady_clock::time_point t0) {
  matrix_status_ = status;
  if (status == QpStatus::solved) {
    switch (settings_.warm_start) {
      case WarmStart::cold: clear_active(); break;
      case WarmStart::previous: refactor_current(); break;
      case WarmStart::given: factor_given(); break;
    }
    // The state-independent half of the warm-start check (V = L^-1 N, chol(V'V)) belongs
    // to the preparation: the next solve only does the g-dependent part.
    if (!factored_) prepare_listed_normals();
  }
  results_.setup_time_us = elapsed_us(t0);
  return status;
}

bool DenseQp::constraints_valid(const MatRef& C, bool transposed) const {
  // Dimensions only: the entries are checked as load_constraints() copies them.
  return C.rows() == (transposed ? n_ : m_) && C.cols() == (transposed ? m_ : n_);
}

QpStatus DenseQp::load_matrices(const MatRef& H, const MatRef& C, bool transposed, HessianTriangle part) {
  upper_factor_ = false;
  borrowed_ = false;
  if (H.rows() != n_ || H.cols() != n_ || !constraints_valid(C, transposed)) return QpStatus::invalid_input;
  auto Hs = Hm();
  if (part == HessianTriangle::lower) {
    // Columns of the lower triangle (contiguous), checked as copied, then mirrored.
    double poison = 0.0;
    for (int j = 0; j < n_; ++j) {
      Hs.col(j).tail(n_ - j) = H.col(j).tail(n_ - j);
      poison += (Hs.col(j).tail(n_ - j).array() * 0.0).sum();
    }
    if (std::isnan(poison)) return QpStatus::invalid_input;
    for (int j = 1; j < n_; ++j)
      for (int i = 0; i < j; ++i) Hs(i, j) = Hs(j, i);
    return load_constraints_and_factor(C, transposed);
  }
  Hs = H;
  // One pass over the pairs (i, j), (j, i) of the copy: finiteness, largest entry, asymmetry.
  double hmax = 0.0;
  double poison = 0.0;
  double asym = 0.0;
  for (int j = 0; j < n_; ++j) {
    const double* col = Hs.col(j).data();
    poison += col[j] * 0.0;
    hmax = std::max(hmax, std::abs(col[j]));
    for (int i = j + 1; i < n_; ++i) {
      const double a = col[i];
      const double b = Hs(j, i);
      poison += a * 0.0 + b * 0.0;
      hmax = std::max(hmax, std::max(std::abs(a), std::abs(b)));
      asym = std::max(asym, std::abs(a - b));
    }
  }
  if (std::isnan(poison)) return QpStatus::invalid_input;
  if (asym > settings_.symmetry_tolerance * hmax) return QpStatus::invalid_input;
  return load_constraints_and_factor(C, transposed);
}

bool DenseQp::load_constraints(const MatRef& C, bool transposed) {
  matrices_changed();
  if (!transposed) {
    Ct_.topLeftCorner(n_, m_) = C.transpose();
  } else {
    // C' as it lies: its columns (the rows of C) are copied contiguously (std::copy_n: Eigen's
    // assignment of a dynamic column made this function 18 % dearer at the RTI step's size).
    for (int i = 0; i < m_; ++i) std::copy_n(C.col(i).data(), n_, Ct_.col(i).data());
  }
  return set_row_scales(Ctm());
}

bool DenseQp::set_row_scales(const MatView& Ct) {
  // Row scales 1 / |C_i|: violations are ranked by distance, not value. |C_i|^2 must be
  // finite, which is also the finiteness check of the entries (NaN or inf for a non-finite
  // one): a row whose squares overflow (entries near 1e154) is not representable for the
  // method (the products with its normal overflow) and is rejected like a non-finite one,
  // instead of a silent scale 1 / inf = 0 that would hide its violations.
  for (int i = 0; i < m_; ++i) {
    const double sq = Ct.col(i).squaredNorm();
    if (!std::isfinite(sq)) return false;
    row_scale_[i] = sq > 0.0 ? 1.0 / std::sqrt(sq) : 1.0;
  }
  return true;
}

template <bool kCopy>
bool DenseQp::factor_rows_finite(const MatView& U) {
  // One pass by columns (contiguous, vectorised): diag(H)_i = |row i of U|^2, which is finite
  // exactly when row i is finite (and H representable: |U_ij| < 1e154), and with kCopy U's
  // upper triangle into L_. Two columns at a time (half the loads and stores of diag), each
  // entry summed in the order of one column at a time.
  double* __restrict diag = hz_.data();
  std::fill(diag, diag + n_, 0.0);
  int j = 0;
  for (; j + 1 < n_; j += 2) {
    const double* __restrict a = U.col(j).data();
    const double* __restrict b = U.col(j + 1).data();
    double* __restrict da = L_.col(j).data();
    double* __restrict db = L_.col(j + 1).data();
    for (int i = 0; i <= j; ++i) {
      const double va = a[i], vb = b[i];
      if constexpr (kCopy) {
        da[i] = va;
        db[i] = vb;
      }
      diag[i] = (diag[i] + va * va) + vb * vb;
    }
    const double vb = b[j + 1];
    if constexpr (kCopy) db[j + 1] = vb;
    diag[j + 1] += vb * vb;
  }
  if (j < n_) {  // odd n: the last column
    const double* __restrict a = U.col(j).data();
    double* __restrict da = L_.col(j).data();
    for (int i = 0; i <= j; ++i) {
      if constexpr (kCopy) da[i] = a[i];
      diag[i] += a[i] * a[i];
    }
  }
  return hz_.head(n_).allFinite();
}

QpStatus DenseQp::factor_pivots() {
  const double dmax = hz_.head(n_).maxCoeff();
  if (!(dmax > 0.0)) return QpStatus::not_convex;
  const double tol = settings_.pivot_tolerance * dmax;
  const MatView F = Lm();
  for (int j = 0; j < n_; ++j)
    if (!(F(j, j) > 0.0 && F(j, j) * F(j, j) > tol)) return QpStatus::not_convex;
  dinv_.head(n_) = F.diagonal().cwiseInverse();
  return QpStatus::solved;
}

QpStatus DenseQp::load_factor(const MatRef& U, const MatRef& C, bool transposed) {
  upper_factor_ = true;
  borrowed_ = false;
  if (U.rows() != n_ || U.cols() != n_ || !constraints_valid(C, transposed)) return QpStatus::invalid_input;
  if (!factor_rows_finite<true>(MatView(U.data(), n_, n_, Eigen::OuterStride<>(U.outerStride()))))
    return QpStatus::invalid_input;
  if (!load_constraints(C, transposed)) return QpStatus::invalid_input;
  return factor_pivots();
}

QpStatus DenseQp::borrow_factor(const MatView& U, const MatView& Ct) {
  upper_factor_ = true;
  borrowed_ = false;
  matrices_changed();
  if (U.rows() != n_ || U.cols() != n_ || U.outerStride() < n_ || Ct.rows() != n_ || Ct.cols() != m_ ||
      (m_ > 0 && Ct.outerStride() < n_))
    return QpStatus::invalid_input;
  borrowed_ = true;
  bu_ = U.data();
  bu_stride_ = U.outerStride();
  bct_ = Ct.data();
  bct_stride_ = Ct.outerStride();
  if (!factor_rows_finite<false>(U)) return QpStatus::invalid_input;
  if (!set_row_scales(Ct)) return QpStatus::invalid_input;
  return factor_pivots();
}

void DenseQp::invert_factor() {
  auto X = Jm();
  auto L = Lm();
  if (upper_factor_) {
    // X(:k, k) = -(X(:k, :k) U(:k, k)) / U(k, k): a sum of X's columns j < k (nonzero in rows
    // 0..j) weighted by U(j, k), four columns per pass over X(:, k). Plain loops: Eigen's
    // triangular matrix-vector product per column took twice as long at n = 43.
    const Eigen::Index ldx = X.outerStride();
    for (int k = 0; k < n_; ++k) {
      double* __restrict xk = X.col(k).data();
      const double* uk = L.col(k).data();
      std::fill(xk, xk + n_, 0.0);
      int j = 0;
      for (; j + 3 < k; j += 4) {
        const double a = uk[j], b = uk[j + 1], c = uk[j + 2], d = uk[j + 3];
        const double* __restrict xa = X.col(j).data();
        const double* __restrict xb = xa + ldx;
        const double* __restrict xc = xb + ldx;
        const double* __restrict xd = xc + ldx;
        for (int i = 0; i <= j; ++i) xk[i] += (a * xa[i] + b * xb[i]) + (c * xc[i] + d * xd[i]);
        xk[j + 1] += (b * xb[j + 1] + c * xc[j + 1]) + d * xd[j + 1];
        xk[j + 2] += c * xc[j + 2] + d * xd[j + 2];
        xk[j + 3] += d * xd[j + 3];
      }
      for (; j < k; ++j) {
        const double a = uk[j];
        const double* __restrict xj = X.col(j).data();
        for (int i = 0; i <= j; ++i) xk[i] += a * xj[i];
      }
      const double inv = dinv_[k];  // 1 / U(k, k), formed by load_factor()
      for (int i = 0; i < k; ++i) xk[i] *= -inv;
      xk[k] = inv;
    }
    J0m() = X.transpose();
    return;
  }
  for (int k = n_ - 1; k >= 0; --k) {
    const double inv = 1.0 / L(k, k);
    const int t = n_ - k - 1;
    X.col(k).head(k).setZero();
    X(k, k) = inv;
    if (t > 0) {
      auto col = X.col(k).tail(t);
      col.noalias() = X.bottomRightCorner(t, t).template triangularView<Eigen::Lower>() * L.col(k).tail(t);
      col *= -inv;
    }
  }
  J0m() = X.transpose();
}

bool DenseQp::cholesky() {
  auto H = Hm();
  auto L = L_.topLeftCorner(n_, n_);
  const double dmax = H.diagonal().maxCoeff();
  if (!(dmax > 0.0)) return false;
  const double tol = settings_.pivot_tolerance * dmax;
  for (int j = 0; j < n_; ++j) {
    auto col = L.col(j).tail(n_ - j);
    col = H.col(j).tail(n_ - j);
    if (j > 0) col.noalias() -= L.block(j, 0, n_ - j, j) * L.row(j).head(j).transpose();
    if (!(col[0] > tol)) return false;
    col[0] = std::sqrt(col[0]);
    col.tail(n_ - j - 1) /= col[0];
  }
  return true;
}

QpStatus DenseQp::load_vectors(const VecRef& g, bool factored, const VecRef& lb, const VecRef& ub, const VecRef& cl,
                               const VecRef& cu) {
  if (matrix_status_ != QpStatus::solved)
    return matrix_status_ == QpStatus::not_convex ? QpStatus::not_convex : QpStatus::invalid_input;
  if (factored && !upper_factor_) return QpStatus::invalid_input;  // ghat needs set_factored_hessian()
  if (g.size() != n_ || lb.size() != n_ || ub.size() != n_ || cl.size() != m_ || cu.size() != m_)
    return QpStatus::invalid_input;
  if (!g.allFinite()) return QpStatus::invalid_input;
  bool crossed = false;
  const auto load = [&](double l, double u, int k) {
    if (std::isnan(l) || std::isnan(u)) return false;
    // Absent sides become +-inf, so that no test below ever sees them as violated.
    lo_[k] = std::abs(l) < kInf ? l : -std::numeric_limits<double>::infinity();
    hi_[k] = std::abs(u) < kInf ? u : std::numeric_limits<double>::infinity();
    crossed = crossed || lo_[k] > hi_[k];
    return true;
  };
  for (int j = 0; j < n_; ++j)
    if (!load(lb[j], ub[j], j)) return QpStatus::invalid_input;
  for (int i = 0; i < m_; ++i)
    if (!load(cl[i], cu[i], n_ + i)) return QpStatus::invalid_input;
  if (crossed) return QpStatus::primal_infeasible;
  g_.head(n_) = g;
  g_factored_ = factored;
  return QpStatus::solved;
}

void DenseQp::form_gradient() {
  if (!g_factored_) return;
  auto t = v_.head(n_);
  upper_triangular::times(Lm(), g_.head(n_), t);
  g_.head(n_) = t;
  g_factored_ = false;
}

void DenseQp::compute_d(int k, int side) {
  auto d = d_.head(n_);
  if (k < n_)
    d = Jm().row(k).transpose();
  else
    d.noalias() = Jm().transpose() * Ctm().col(k - n_);
  if (side > 0) d = -d;
}

void DenseQp::givens(double a, double b, double& c, double& s, double& h) {
  const double h2 = a * a + b * b;
  if (h2 > 1e-290 && h2 < 1e290) {
    h = std::sqrt(h2);
  } else {
    const double m = std::max(std::abs(a), std::abs(b));
    const double ar = a / m, br = b / m;
    h = m * std::sqrt(ar * ar + br * br);
  }
  c = a / h;
  s = b / h;
}

void DenseQp::rotate_j(int a, int b, double c, double s) {
  double* x = J_.col(a).data();
  double* y = J_.col(b).data();
  for (int i = 0; i < n_; ++i) {
    const double xi = x[i];
    const double yi = y[i];
    x[i] = c * xi + s * yi;
    y[i] = c * yi - s * xi;
  }
}

void DenseQp::add_active(int k, int side, double multiplier, bool equality) {
  double c = 1.0;
  double s = 0.0;
  double h = 0.0;
  for (int j = n_ - 1; j > q_; --j) {  // zero d below position q, rotating J alike
    if (d_[j] == 0.0) continue;
    givens(d_[j - 1], d_[j], c, s, h);
    d_[j - 1] = h;
    d_[j] = 0.0;
    rotate_j(j - 1, j, c, s);
  }
  R_.col(q_).head(q_ + 1) = d_.head(q_ + 1);
  listed_ready_ = false;
  append_entry(k, side, multiplier, equality);
}

void DenseQp::append_entry(int k, int side, double multiplier, bool equality) {
  act_idx_[q_] = k;
  act_side_[q_] = side;
  act_eq_[q_] = equality ? 1 : 0;
  u_[q_] = multiplier;
  state_[k] = side;
  ++q_;
}

void DenseQp::erase_entry(int l) {
  state_[act_idx_[l]] = 0;
  for (int j = l; j < q_ - 1; ++j) {
    act_idx_[j] = act_idx_[j + 1];
    act_side_[j] = act_side_[j + 1];
    act_eq_[j] = act_eq_[j + 1];
    u_[j] = u_[j + 1];
  }
}

void DenseQp::drop_active(int l) {
  const int q = q_;
  listed_ready_ = false;
  erase_entry(l);
  for (int j = l; j < q - 1; ++j) R_.col(j).head(j + 2) = R_.col(j + 1).head(j + 2);
  double c = 1.0;
  double s = 0.0;
  double h = 0.0;
  for (int j = l; j < q - 1; ++j) {  // R is Hessenberg from column l: zero its subdiagonal
    if (R_(j + 1, j) == 0.0) continue;
    givens(R_(j, j), R_(j + 1, j), c, s, h);
    R_(j, j) = h;
    R_(j + 1, j) = 0.0;
    for (int col = j + 1; col < q - 1; ++col) {
      const double x = R_(j, col);
      const double y = R_(j + 1, col);
      R_(j, col) = c * x + s * y;
      R_(j + 1, col) = c * y - s * x;
    }
    rotate_j(j, j + 1, c, s);
  }
  --q_;
}

void DenseQp::clear_active() {
  for (int j = 0; j < q_; ++j) state_[act_idx_[j]] = 0;
  q_ = 0;
  factored_ = false;  // J = J0, built when needed
  factor_is_given_ = false;
  listed_ready_ = false;
}

void DenseQp::ensure_factor() {
  if (factored_) return;
  if (!j0_valid_) {
    invert_factor();
    j0_valid_ = true;
  }
  const int q = q_;
  tmp_idx_.head(q) = act_idx_.head(q);
  tmp_side_.head(q) = act_side_.head(q);
  for (int j = 0; j < q; ++j) state_[act_idx_[j]] = 0;
  q_ = 0;
  Jm() = J0m();  // overwrites V (prepare_listed_normals)
  listed_ready_ = false;
  factored_ = true;
  for (int j = 0; j < q; ++j) try_add(tmp_idx_[j], tmp_side_[j]);
}

void DenseQp::drop_listed(int l) {
  erase_entry(l);
  listed_ready_ = false;
  --q_;
}

bool DenseQp::solved_without_factor(bool& pd_fresh) {
  pd_fresh = false;
  for (int k = 0; k < n_ + m_; ++k)
    if (state_[k] == 0 && is_equality(k)) return false;  // step 2 of run() would add it
  if (!listed_ready_) prepare_listed_normals();
  if (!listed_independent_) return false;
  listed_primal_dual();  // the same arithmetic as the listed form's: a repeated solve is bitwise
  pd_fresh = true;  // run_listed() may start from these z, u (clamping changes neither test)
  for (int j = 0; j < q_; ++j)
    if (act_eq_[j] == 0 && u_[j] < -settings_.dual_tolerance) return false;
  clamp_multipliers();
  int p = -1;
  int side = 0;
  return !most_violated(p, side);
}

void DenseQp::listed_normal(int k, int side, Eigen::Ref<Eigen::VectorXd> v) {
  const auto L = Lm();
  const double sign = side < 0 ? 1.0 : -1.0;  // n_k = -side a_k
  if (k < n_) {
    v.setZero();
    v[k] = sign;
    if (!upper_factor_) {
      // L^-1 e_k is zero above k: solve with the trailing block only (the RTI's bounds are
      // mostly the slacks, the last variables).
      L.bottomRightCorner(n_ - k, n_ - k).template triangularView<Eigen::Lower>().solveInPlace(v.tail(n_ - k));
    } else if (L.col(k).head(k).isZero(0.0)) {
      v[k] /= L(k, k);  // U^-1 e_k = e_k / U(k,k) (a slack: nothing couples it to earlier variables)
    } else {
      // U^-1 e_k is zero below k.
      upper_triangular::solve_in_place(L.topLeftCorner(k + 1, k + 1), dinv_.head(k + 1), v.head(k + 1));
    }
  } else {
    v = sign * Ctm().col(k - n_);
    solve_factor(v);
  }
}

void DenseQp::prepare_listed_normals() {
  listed_ready_ = true;
  listed_independent_ = false;
  listed_well_conditioned_ = false;
  const int q = q_;
  auto V = J_.topLeftCorner(n_, q);
  for (int j = 0; j < q; ++j) listed_normal(act_idx_[j], act_side_[j], V.col(j));
  auto W = R_.topLeftCorner(q, q);
  const double tol = settings_.dependence_tolerance;
  bool well = true;
  for (int j = 0; j < q; ++j) {
    const auto vj = V.col(j);
    for (int i = j; i < q; ++i) W(i, j) = V.col(i).dot(vj);
    const double size_sq = W(j, j);
    double piv = size_sq - W.row(j).head(j).squaredNorm();
    if (!(piv > tol * tol * size_sq)) return;
    well = well && piv >= kListedFreePart * kListedFreePart * size_sq;
    piv = std::sqrt(piv);
    W(j, j) = piv;
    for (int i = j + 1; i < q; ++i) W(i, j) = (W(i, j) - W.row(i).head(j).dot(W.row(j).head(j))) / piv;
  }
  listed_independent_ = true;
  listed_well_conditioned_ = well;
}

double DenseQp::project_on_listed() {
  const int q = q_;
  const auto d = d_.head(n_);
  auto w = step_.head(n_);
  w = d;
  if (q == 0) return w.squaredNorm();
  const auto V = J_.topLeftCorner(n_, q);
  const auto Wl = R_.topLeftCorner(q, q).template triangularView<Eigen::Lower>();
  auto rho = v_.head(q);
  auto r = r_.head(q);
  auto e = e_.head(q);
  // Classical Gram-Schmidt against V through W, twice (the second pass removes what rounding
  // left in the span): rho = W^-1 V'd, r = W^-T rho, w = d - V r.
  for (int j = 0; j < q; ++j) rho[j] = V.col(j).dot(d);
  Wl.solveInPlace(rho);
  r = rho;
  Wl.transpose().solveInPlace(r);
  for (int j = 0; j < q; ++j) w -= r[j] * V.col(j);
  for (int j = 0; j < q; ++j) e[j] = V.col(j).dot(w);
  Wl.solveInPlace(e);
  rho += e;
  Wl.transpose().solveInPlace(e);
  r += e;
  for (int j = 0; j < q; ++j) w -= e[j] * V.col(j);
  return w.squaredNorm();
}

void DenseQp::listed_primal_dual() {
  const int q = q_;
  auto y = w_.head(n_);
  y = g_.head(n_);
  if (!g_factored_) solve_factor(y);  // y = F^-1 g (ghat already is)
  const auto V = J_.topLeftCorner(n_, q);
  for (int j = 0; j < q; ++j) u_[j] = rhs(act_idx_[j], act_side_[j]) + V.col(j).dot(y);
  auto z = z_.head(n_);
  z = -y;
  if (q > 0) {
    const auto Wl = R_.topLeftCorner(q, q).template triangularView<Eigen::Lower>();
    Wl.solveInPlace(u_.head(q));
    Wl.transpose().solveInPlace(u_.head(q));
    for (int j = 0; j < q; ++j) z += u_[j] * V.col(j);
  }
  solve_factor_transposed(z);
}

void DenseQp::add_listed(int k, int side, double multiplier, bool equality, double free_sq) {
  const int q = q_;
  J_.col(q).head(n_) = d_.head(n_);
  R_.row(q).head(q) = v_.head(q).transpose();
  R_(q, q) = std::sqrt(free_sq);
  append_entry(k, side, multiplier, equality);
}

void DenseQp::drop_listed_normal(int l) {
  const int q = q_;
  erase_entry(l);
  for (int j = l; j < q - 1; ++j) J_.col(j).head(n_) = J_.col(j + 1).head(n_);
  // V'V loses row and column l: W (lower, W W' = V'V) loses row l, after which rows l.. have
  // one entry right of the diagonal; rotating columns (j, j+1) zeroes it and keeps W W'.
  for (int i = l; i < q - 1; ++i) R_.row(i).head(i + 2) = R_.row(i + 1).head(i + 2);
  double c = 1.0;
  double s = 0.0;
  double h = 0.0;
  for (int j = l; j < q - 1; ++j) {
    if (R_(j, j + 1) == 0.0) continue;
    givens(R_(j, j), R_(j, j + 1), c, s, h);
    R_(j, j) = h;
    R_(j, j + 1) = 0.0;
    for (int i = j + 1; i < q - 1; ++i) {
      const double x = R_(i, j);
      const double y = R_(i, j + 1);
      R_(i, j) = c * x + s * y;
      R_(i, j + 1) = c * y - s * x;
    }
  }
  --q_;
}

int DenseQp::most_negative_multiplier() const {
  int worst = -1;
  double lowest = -settings_.dual_tolerance;
  for (int j = 0; j < q_; ++j) {
    if (act_eq_[j] == 0 && u_[j] < lowest) {
      lowest = u_[j];
      worst = j;
    }
  }
  return worst;
}

int DenseQp::first_blocking(double& t1) const {
  int block = -1;
  t1 = std::numeric_limits<double>::infinity();
  for (int j = 0; j < q_; ++j) {
    if (act_eq_[j] == 0 && r_[j] > 0.0) {
      const double t = std::max(u_[j], 0.0) / r_[j];
      if (t < t1) {
        t1 = t;
        block = j;
      }
    }
  }
  return block;
}

bool DenseQp::run_listed(QpStatus& status, bool pd_fresh) {
  int& iterations = results_.iterations;
  int& changes = results_.active_set_changes;
  if (!settings_.listed_form) return false;
  if (!listed_ready_) prepare_listed_normals();
  if (!listed_independent_ || !listed_well_conditioned_) return false;
  // 2. Equalities join (as in run()).
  for (int k = 0; k < n_ + m_; ++k) {
    if (state_[k] != 0 || !is_equality(k)) continue;
    listed_normal(k, -1, d_.head(n_));
    const double free_sq = project_on_listed();
    if (!independent(free_sq)) continue;
    if (!well_conditioned(free_sq)) return false;
    add_listed(k, -1, 0.0, true, free_sq);
    pd_fresh = false;  // the list changed: z, u from solved_without_factor() are stale
    ++changes;
  }
  // 3. The set as equalities; the most negative inequality multiplier leaves while one is.
  for (;;) {
    if (!pd_fresh) listed_primal_dual();
    pd_fresh = false;
    const int worst = most_negative_multiplier();
    if (worst < 0) break;
    drop_listed_normal(worst);
    ++changes;
    ++iterations;
  }
  clamp_multipliers();
  // 4. Dual steps, as in run() with the directions from V and W.
  bool fresh = true;
  for (;;) {
    int p = -1;
    int side = 0;
    if (!most_violated(p, side)) {
      if (fresh) {
        status = QpStatus::solved;
        return true;
      }
      listed_primal_dual();
      clamp_multipliers();
      fresh = true;
      continue;
    }
    fresh = false;
    double up = 0.0;
    for (;;) {
      if (iterations >= max_iterations_) {
        status = QpStatus::max_iterations;
        return true;
      }
      ++iterations;
      listed_normal(p, side, d_.head(n_));
      const double free_sq = project_on_listed();
      const int q = q_;
      double t1 = 0.0;
      const int block = first_blocking(t1);
      if (!independent(free_sq)) {
        if (block < 0) {
          status = QpStatus::primal_infeasible;
          return true;
        }
        u_.head(q) -= t1 * r_.head(q);
        up += t1;
        drop_listed_normal(block);
        ++changes;
        continue;
      }
      if (!well_conditioned(free_sq)) {
        --iterations;  // no step taken: the J form starts over from the list (step 3)
        return false;
      }
      const double slack = side < 0 ? value(p) - lo_[p] : hi_[p] - value(p);
      const double t2 = std::max(-slack / free_sq, 0.0);
      const double t = std::min(t1, t2);
      solve_factor_transposed(step_.head(n_));  // the primal direction L^-T (d - V r)
      z_.head(n_) += t * step_.head(n_);
      if (q > 0) u_.head(q) -= t * r_.head(q);
      up += t;
      if (t2 <= t1) {
        add_listed(p, side, up, is_equality(p), free_sq);
        ++changes;
        break;
      }
      drop_listed_normal(block);
      ++changes;
    }
  }
}

void DenseQp::factor_given() {
  clear_active();
  ensure_factor();
  for (int j = 0; j < n_; ++j)
    if (given_[j] != 0) try_add(j, given_[j]);
  for (int i = 0; i < m_; ++i)
    if (given_[ncap_ + i] != 0) try_add(n_ + i, given_[ncap_ + i]);
  factor_is_given_ = true;
}

bool DenseQp::try_add(int k, int side) {
  compute_d(k, side);
  if (!independent(free_part_sq())) return false;
  add_active(k, side, 0.0, is_equality(k));
  return true;
}

void DenseQp::recompute_primal_dual() {
  const int q = q_;
  const int f = n_ - q;
  auto z = z_.head(n_);
  form_gradient();
  w_.head(n_).noalias() = Jm().transpose() * g_.head(n_);
  if (q > 0) {
    for (int j = 0; j < q; ++j) v_[j] = rhs(act_idx_[j], act_side_[j]);
    const auto R1 = R_.topLeftCorner(q, q);
    upper_triangular::transposed_solve_in_place(R1, v_.head(q));
    z.noalias() = Jm().leftCols(q) * v_.head(q);
    u_.head(q) = v_.head(q) + w_.head(q);
    upper_triangular::solve_in_place(R1, u_.head(q));
  } else {
    z.setZero();
  }
  if (f > 0) z.noalias() -= Jm().rightCols(f) * w_.segment(q, f);
}

bool DenseQp::most_violated(int& p, int& side) {
  if (m_ > 0) cz_.head(m_).noalias() = Ctm().transpose() * z_.head(n_);
  const double tol = settings_.primal_tolerance;
  double best = 0.0;
  p = -1;
  const auto consider = [&](int k, double val, double scale) {
    if (state_[k] != 0) return;
    const double below = lo_[k] - val;
    const double above = val - hi_[k];
    if (below > tol && below * scale > best) {
      best = below * scale;
      p = k;
      side = -1;
    } else if (above > tol && above * scale > best) {
      best = above * scale;
      p = k;
      side = 1;
    }
  };
  for (int j = 0; j < n_; ++j) consider(j, z_[j], 1.0);
  for (int i = 0; i < m_; ++i) consider(n_ + i, cz_[i], row_scale_[i]);
  return p >= 0;
}

QpStatus DenseQp::run() {
  int& iterations = results_.iterations;
  int& changes = results_.active_set_changes;

  // 1. The starting set loses sides that are now absent and learns which entries are equalities.
  for (int j = q_ - 1; j >= 0; --j) {
    const int k = act_idx_[j];
    if (!std::isfinite(act_side_[j] < 0 ? lo_[k] : hi_[k])) {
      if (factored_)
        drop_active(j);
      else
        drop_listed(j);
      ++changes;
    } else {
      act_eq_[j] = is_equality(k) ? 1 : 0;
    }
  }
  if (!factored_) {
    bool pd_fresh = false;
    if (solved_without_factor(pd_fresh)) return QpStatus::solved;
    QpStatus status = QpStatus::solved;
    if (run_listed(status, pd_fresh)) return status;
  }
  results_.orthogonal_form = true;
  ensure_factor();
  // 2. Equalities join it (a dependent one is left to the dual steps, which prove it
  //    consistent or the QP infeasible).
  for (int k = 0; k < n_ + m_; ++k) {
    if (state_[k] != 0 || !is_equality(k)) continue;
    compute_d(k, -1);
    if (!independent(free_part_sq())) continue;
    add_active(k, -1, 0.0, true);
    ++changes;
  }
  // 3. Minimise on the set as equalities; while an inequality's multiplier is clearly
  //    negative, drop the worst. What remains is dual feasible: a valid start for the method.
  for (;;) {
    recompute_primal_dual();
    const int worst = most_negative_multiplier();
    if (worst < 0) break;
    drop_active(worst);
    ++changes;
    ++iterations;
  }
  clamp_multipliers();

  // 4. Dual steps: add the most violated constraint p, dropping blocking ones on the way.
  bool fresh = true;  // z, u recomputed from the factorisation since the last step
  for (;;) {
    int p = -1;
    int side = 0;
    if (!most_violated(p, side)) {
      if (fresh) return QpStatus::solved;
      // Steps update z and u incrementally; confirm on values recomputed from the factors.
      recompute_primal_dual();
      clamp_multipliers();
      fresh = true;
      continue;
    }
    fresh = false;
    double up = 0.0;  // multiplier p has gathered so far
    for (;;) {
      if (iterations >= max_iterations_) return QpStatus::max_iterations;
      ++iterations;
      compute_d(p, side);
      const int q = q_;
      const double free_sq = free_part_sq();
      if (q > 0) {
        r_.head(q) = d_.head(q);  // dual direction r = R^-1 d1
        upper_triangular::solve_in_place(R_.topLeftCorner(q, q), r_.head(q));
      }
      double t1 = 0.0;
      const int block = first_blocking(t1);
      if (!independent(free_sq)) {
        // No primal direction: p is a combination of active normals. Only a dual step
        // remains; if nothing can block it, p can never be satisfied.
        if (block < 0) return QpStatus::primal_infeasible;
        u_.head(q) -= t1 * r_.head(q);
        up += t1;
        drop_active(block);
        ++changes;
        continue;
      }
      step_.head(n_).noalias() = Jm().rightCols(n_ - q) * d_.segment(q, n_ - q);
      const double slack = side < 0 ? value(p) - lo_[p] : hi_[p] - value(p);
      const double t2 = std::max(-slack / free_sq, 0.0);  // full step: p becomes active
      const double t = std::min(t1, t2);
      z_.head(n_) += t * step_.head(n_);
      if (q > 0) u_.head(q) -= t * r_.head(q);
      up += t;
      if (t2 <= t1) {
        add_active(p, side, up, is_equality(p));
        ++changes;
        break;
      }
      drop_active(block);
      ++changes;
    }
  }
}

void DenseQp::extract_results(QpStatus status) {
  DenseQpResults& res = results_;
  res.status = status;
  const auto z = z_.head(n_);
  auto hz = hz_.head(n_);
  res.z.setZero();
  res.z.head(n_) = z;
  res.y_bound.setZero();
  res.y_row.setZero();
  res.active_set.setZero();
  // With report_residuals: the objective, and hz = H z + g, to which the loop below adds
  // y_b + C' y_r (the stationarity residual).
  const bool report = settings_.report_residuals;
  if (report && g_factored_) {  // with t = U' z: z'Hz = t't, g'z = ghat't, H z + g = U (t + ghat)
    auto t = v_.head(n_);
    upper_triangular::transposed_times(Lm(), z, t);
    res.objective = 0.5 * t.squaredNorm() + g_.head(n_).dot(t);
    t += g_.head(n_);
    upper_triangular::times(Lm(), t, hz);
  } else if (report) {
    if (upper_factor_) {  // H z = U (U' z)
      auto t = v_.head(n_);
      upper_triangular::transposed_times(Lm(), z, t);
      upper_triangular::times(Lm(), t, hz);
    } else {
      hz.noalias() = Hm() * z;
    }
    res.objective = 0.5 * z.dot(hz) + g_.head(n_).dot(z);
    hz += g_.head(n_);
  }
  for (int j = 0; j < q_; ++j) {
    const int k = act_idx_[j];
    const double y = act_side_[j] * u_[j];
    if (k < n_) {
      res.y_bound[k] = y;
      if (report) hz[k] += y;
    } else {
      res.y_row[k - n_] = y;
      if (report) hz += y * Ctm().col(k - n_);
    }
    res.active_set[k < n_ ? k : ncap_ + (k - n_)] = act_eq_[j] != 0 ? (y > 0.0 ? 1 : -1) : act_side_[j];
  }
  if (!report) {
    res.objective = res.primal_residual = res.dual_residual = std::numeric_limits<double>::quiet_NaN();
    return;
  }
  res.dual_residual = hz.lpNorm<Eigen::Infinity>();
  // A solved run ends on a violation check of this very z, which left C z in cz_.
  if (m_ > 0 && status != QpStatus::solved) cz_.head(m_).noalias() = Ctm().transpose() * z;
  double viol = 0.0;
  for (int k = 0; k < n_ + m_; ++k) {
    const double val = k < n_ ? z_[k] : cz_[k - n_];
    viol = std::max({viol, lo_[k] - val, val - hi_[k]});
  }
  res.primal_residual = viol;
}
}  // namespace sightline
