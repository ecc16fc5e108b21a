#pragma once
// OcpNlp: the same multiple-shooting NLP that RtiSolver and SqpSolver solve, exposed through NlpProblem
// so IpoptSolver (compiled in src/) can solve it as reference and fallback.
//   w = (x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, x_N, s),  x_0 fixed by its bounds,
//   g = (Phi(x_k, u_k) - x_{k+1} = 0,  path rows with slacks,  u_k - u_{k-1} rate rows).
// Exact first derivatives. The Hessian is by default the Gauss-Newton one of the objective
// (constraint curvature omitted: positive semidefinite, so Ipopt needs no inertia correction);
// with HessianModel::exact it is the Lagrangian's (Ocp::add_curvature), indefinite in general.
// The set of path rows is frozen at construction.

#include <vector>

#include "sightline/ocp/ocp.hpp"
#include "sightline/solvers/nlp_problem.hpp"

namespace sightline {

template <class OcpT>
class OcpNlp final : public NlpProblem {
 public:
  static constexpr int nx = OcpT::nx, nu = OcpT::nu, ns = OcpT::max_slacks, nz = nx + nu;
  using State = typename OcpT::State;
  using Input = typename OcpT::Input;

  /// The problem for initial state x0, started from the trajectory (x, u) (hover at x0 if empty).
  OcpNlp(const OcpT& ocp, const State& x0, const std::vector<State>& x = {}, const std::vector<Input>& u = {});

  /// The Hessian hessian_values() gives (gauss_newton by default).
  void set_hessian(HessianModel h) {
    if (h != HessianModel::gauss_newton && h != HessianModel::exact)
      throw InvalidArgument("OcpNlp.hessian", fmt::format("{}", static_cast<int>(h)), "must be gauss_newton or exact");
    hessian_ = h;
  }
  [[nodiscard]] HessianModel hessian() const noexcept { return hessian_; }

  [[nodiscard]] int xi(int k) const { return k * nz; }
  [[nodiscard]] int ui(int k) const { return k * nz + nx; }
  [[nodiscard]] int si() const { return N_ * nz + nx; }

  [[nodiscard]] int num_variables() const override { return N_ * nz + nx + ns; }
  [[nodiscard]] int num_constraints() const override {
    return N_ * nx + static_cast<int>(path_.size() + rate_.size());
  }

  void bounds(VecRef w_lb, VecRef w_ub, VecRef g_lb, VecRef g_ub) const override;

  void initial_guess(VecRef w0) const override;

  [[nodiscard]] double objective(const CVecRef& w) override;

  void gradient(const CVecRef& w, VecRef grad) override;

  void constraints(const CVecRef& w, VecRef g) override;

  [[nodiscard]] int jacobian_nonzeros() const override {
    return N_ * (nx * nz + nx) + static_cast<int>(path_.size()) * (nx + 1) + 2 * static_cast<int>(rate_.size());
  }

  void jacobian_structure(IVecRef rows, IVecRef cols) const override;

  void jacobian_values(const CVecRef& w, VecRef values) override;

  [[nodiscard]] int hessian_nonzeros() const override { return N_ * nz * (nz + 1) / 2 + nx * (nx + 1) / 2 + ns; }

  void hessian_structure(IVecRef rows, IVecRef cols) const override;

  void hessian_values(const CVecRef& w, double sigma, const CVecRef&, VecRef values) override;

  /// The trajectory in w.
  void unpack(const Eigen::VectorXd& w, std::vector<State>& x, std::vector<Input>& u) const;

 private:
  struct PathRef {
    int k, r, c;
  };
  struct RateRef {
    int k, i;
  };
  static bool lower_side(const typename OcpT::Rows& rows, const PathRef& p) {
    const bool two = rows.lower[p.r] > -kInf && rows.upper[p.r] < kInf;
    return two ? p.c == 0 : rows.lower[p.r] > -kInf;
  }

  OcpT ocp_;
  State x0_;
  int N_;
  std::vector<State> x_init_;
  std::vector<Input> u_init_;
  std::vector<PathRef> path_;
  std::vector<RateRef> rate_;
  HessianModel hessian_ = HessianModel::gauss_newton;
  typename OcpT::CurvatureWorkspace cws_;
  std::vector<typename OcpT::RowMultipliers> yrow_;
};

// Out of class, so that `extern template class OcpNlp<...>` (solvers/paper_rti_solver.hpp) keeps
// the translation units that include it from instantiating the NLP again.
template <class OcpT>
OcpNlp<OcpT>::OcpNlp(const OcpT& ocp, const State& x0, const std::vector<State>& x, const std::vector<Input>& u)
    : ocp_(ocp), x0_(x0), N_(ocp.horizon()) {
  check::finite("OcpNlp.x0", x0);
  x_init_ = x.empty() ? std::vector<State>(N_ + 1, x0) : x;
  u_init_ = u.empty() ? std::vector<Input>(N_, ocp.hover()) : u;
  if (static_cast<int>(x_init_.size()) != N_ + 1 || static_cast<int>(u_init_.size()) != N_)
    throw InvalidArgument("OcpNlp.initial_trajectory", fmt::format("{} states, {} inputs", x_init_.size(), u_init_.size()),
                          fmt::format("must hold {} states and {} inputs", N_ + 1, N_));
  // Freeze the path rows: (node, row, copy) triples.
  typename OcpT::Rows rows;
  for (int k = 1; k <= N_; ++k) {
    ocp_.path_rows(k, x0, rows, false);
    for (int r = 0; r < rows.count; ++r) {
      const bool two = rows.lower[r] > -kInf && rows.upper[r] < kInf;
      const int copies = rows.slack[r] >= 0 && two ? 2 : 1;
      for (int c = 0; c < copies; ++c) path_.push_back({k, r, c});
    }
  }
  for (int k = 1; k < N_; ++k)
    for (int i = 0; i < nu; ++i)
      if (ocp_.settings().du_max[i] < kInf) rate_.push_back({k, i});
  cws_ = ocp_.curvature_workspace();
  yrow_.resize(static_cast<std::size_t>(N_) + 1);
}

template <class OcpT>
void OcpNlp<OcpT>::bounds(VecRef w_lb, VecRef w_ub, VecRef g_lb, VecRef g_ub) const {
  w_lb.setConstant(-kInf);
  w_ub.setConstant(kInf);
  w_lb.segment<nx>(0) = x0_;
  w_ub.segment<nx>(0) = x0_;
  for (int k = 0; k < N_; ++k) {
    Input lb, ub;
    ocp_.input_bounds(k, lb, ub);
    w_lb.segment<nu>(ui(k)) = lb;
    w_ub.segment<nu>(ui(k)) = ub;
  }
  for (int s = 0; s < ns; ++s) {
    w_lb[si() + s] = 0.0;
    w_ub[si() + s] = ocp_.slack_in_use(s) ? kInf : 0.0;
  }
  g_lb.head(N_ * nx).setZero();
  g_ub.head(N_ * nx).setZero();
  typename OcpT::Rows rows;
  int c = N_ * nx;
  for (const auto& p : path_) {
    ocp_.path_rows(p.k, x0_, rows, false);
    double lo = rows.lower[p.r], hi = rows.upper[p.r];
    if (rows.slack[p.r] >= 0) {
      if (lower_side(rows, p)) hi = kInf;
      else lo = -kInf;
    }
    g_lb[c] = lo;
    g_ub[c++] = hi;
  }
  for (const auto& q : rate_) {
    g_lb[c] = -ocp_.settings().du_max[q.i];
    g_ub[c++] = ocp_.settings().du_max[q.i];
  }
}

template <class OcpT>
void OcpNlp<OcpT>::initial_guess(VecRef w0) const {
  w0.setZero();
  for (int k = 0; k <= N_; ++k) w0.segment<nx>(xi(k)) = x_init_[k];
  w0.segment<nx>(0) = x0_;
  for (int k = 0; k < N_; ++k) w0.segment<nu>(ui(k)) = u_init_[k];
}

template <class OcpT>
double OcpNlp<OcpT>::objective(const CVecRef& w) {
  double f = 0.0;
  for (int k = 0; k < N_; ++k) f += ocp_.node_cost(k, w.segment<nx>(xi(k)), w.segment<nu>(ui(k)));
  f += ocp_.node_cost(N_, w.segment<nx>(xi(N_)), Input::Zero());
  return f + ocp_.slack_cost(w.segment<ns>(si()));
}

template <class OcpT>
void OcpNlp<OcpT>::gradient(const CVecRef& w, VecRef grad) {
  grad.setZero();
  typename OcpT::Quadratic q;
  for (int k = 0; k <= N_; ++k) {
    const Input u = k < N_ ? Input(w.segment<nu>(ui(k))) : Input::Zero();
    ocp_.node_quadratic(k, w.segment<nx>(xi(k)), u, q);
    grad.segment<nx>(xi(k)) = q.q;
    if (k < N_) grad.segment<nu>(ui(k)) = q.r;
  }
  for (int s = 0; s < ns; ++s)
    if (ocp_.slack_in_use(s))
      grad[si() + s] = ocp_.slack_penalty(s).l1 + 2.0 * ocp_.slack_penalty(s).l2 * w[si() + s];
}

template <class OcpT>
void OcpNlp<OcpT>::constraints(const CVecRef& w, VecRef g) {
  for (int k = 0; k < N_; ++k) {
    State xn;
    ocp_.integrate(w.segment<nx>(xi(k)), w.segment<nu>(ui(k)), xn);
    g.segment<nx>(k * nx) = xn - w.segment<nx>(xi(k + 1));
  }
  typename OcpT::Rows rows;
  int c = N_ * nx, last = -1;
  for (const auto& p : path_) {
    if (p.k != last) ocp_.path_rows(p.k, w.segment<nx>(xi(p.k)), rows, false);
    last = p.k;
    double v = rows.g[p.r];
    const int s = rows.slack[p.r];
    if (s >= 0) v += (lower_side(rows, p) ? 1.0 : -1.0) * w[si() + s];
    g[c++] = v;
  }
  for (const auto& q : rate_) g[c++] = w[ui(q.k) + q.i] - w[ui(q.k - 1) + q.i];
}

template <class OcpT>
void OcpNlp<OcpT>::jacobian_structure(IVecRef rows, IVecRef cols) const {
  int e = 0;
  for (int k = 0; k < N_; ++k) {
    for (int i = 0; i < nx; ++i) {
      for (int j = 0; j < nz; ++j) rows[e] = k * nx + i, cols[e++] = xi(k) + j;
      rows[e] = k * nx + i, cols[e++] = xi(k + 1) + i;
    }
  }
  typename OcpT::Rows pr;
  int c = N_ * nx;
  for (const auto& p : path_) {
    ocp_.path_rows(p.k, x0_, pr, false);
    for (int j = 0; j < nx; ++j) rows[e] = c, cols[e++] = xi(p.k) + j;
    rows[e] = c, cols[e++] = si() + std::max(pr.slack[p.r], 0);  // coefficient 0 when hard
    ++c;
  }
  for (const auto& q : rate_) {
    rows[e] = c, cols[e++] = ui(q.k) + q.i;
    rows[e] = c, cols[e++] = ui(q.k - 1) + q.i;
    ++c;
  }
}

template <class OcpT>
void OcpNlp<OcpT>::jacobian_values(const CVecRef& w, VecRef values) {
  int e = 0;
  typename OcpT::StateJacobian A;
  typename OcpT::InputJacobian B;
  for (int k = 0; k < N_; ++k) {
    State xn;
    ocp_.integrate(w.segment<nx>(xi(k)), w.segment<nu>(ui(k)), xn, A, B);
    for (int i = 0; i < nx; ++i) {
      for (int j = 0; j < nx; ++j) values[e++] = A(i, j);
      for (int j = 0; j < nu; ++j) values[e++] = B(i, j);
      values[e++] = -1.0;
    }
  }
  typename OcpT::Rows rows;
  int last = -1;
  for (const auto& p : path_) {
    if (p.k != last) ocp_.path_rows(p.k, w.segment<nx>(xi(p.k)), rows, true);
    last = p.k;
    for (int j = 0; j < nx; ++j) values[e++] = rows.J(p.r, j);
    values[e++] = rows.slack[p.r] >= 0 ? (lower_side(rows, p) ? 1.0 : -1.0) : 0.0;
  }
  for (std::size_t q = 0; q < rate_.size(); ++q) {
    values[e++] = 1.0;
    values[e++] = -1.0;
  }
}

template <class OcpT>
void OcpNlp<OcpT>::hessian_structure(IVecRef rows, IVecRef cols) const {
  int e = 0;
  for (int k = 0; k <= N_; ++k) {
    const int n = k < N_ ? nz : nx;  // the terminal node has no input
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) rows[e] = xi(k) + i, cols[e++] = xi(k) + j;
  }
  for (int s = 0; s < ns; ++s) rows[e] = si() + s, cols[e++] = si() + s;
}

template <class OcpT>
void OcpNlp<OcpT>::hessian_values(const CVecRef& w, double sigma, const CVecRef& lambda, VecRef values) {
  int e = 0;
  typename OcpT::Quadratic q;
  Matrix<nz, nz> Hk;
  const bool exact = hessian_ == HessianModel::exact;
  if (exact) {  // the path rows' multipliers per node and row (copies of a row add up)
    for (auto& y : yrow_) y.fill(0.0);
    int c = N_ * nx;
    for (const auto& p : path_) yrow_[static_cast<std::size_t>(p.k)][static_cast<std::size_t>(p.r)] += lambda[c++];
  }
  for (int k = 0; k <= N_; ++k) {
    const Input u = k < N_ ? Input(w.segment<nu>(ui(k))) : Input::Zero();
    ocp_.node_quadratic(k, w.segment<nx>(xi(k)), u, q);
    Hk.setZero();
    Hk.template topLeftCorner<nx, nx>() = q.Q;
    if (k < N_) {
      Hk.template bottomLeftCorner<nu, nx>() = q.S;
      Hk.template bottomRightCorner<nu, nu>() = q.R;
    }
    Hk *= sigma;
    if (exact) {
      const State lam = k < N_ ? State(lambda.template segment<nx>(k * nx)) : State::Zero();
      ocp_.add_curvature(k, w.segment<nx>(xi(k)), u, sigma, lam, yrow_[static_cast<std::size_t>(k)], cws_, Hk);
    }
    const int n = k < N_ ? nz : nx;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) values[e++] = Hk(i, j);
  }
  for (int s = 0; s < ns; ++s) values[e++] = ocp_.slack_in_use(s) ? sigma * 2.0 * ocp_.slack_penalty(s).l2 : 0.0;
}

template <class OcpT>
void OcpNlp<OcpT>::unpack(const Eigen::VectorXd& w, std::vector<State>& x, std::vector<Input>& u) const {
  x.resize(N_ + 1);
  u.resize(N_);
  for (int k = 0; k <= N_; ++k) x[k] = w.segment<nx>(xi(k));
  for (int k = 0; k < N_; ++k) u[k] = w.segment<nu>(ui(k));
}

}  // namespace sightline
