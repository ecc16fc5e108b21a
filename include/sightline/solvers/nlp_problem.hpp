#pragma once
// A type-erased smooth NLP  min f(w)  s.t.  g_lb <= g(w) <= g_ub,  w_lb <= w <= w_ub,
// the one interface through which IpoptSolver (compiled in src/) sees any Ocp.

#include <Eigen/Core>

#include "sightline/core/types.hpp"  // kInf

namespace sightline {

class NlpProblem {
 public:
  using Vec = Eigen::VectorXd;
  using IVec = Eigen::VectorXi;
  using VecRef = Eigen::Ref<Vec>;
  using IVecRef = Eigen::Ref<IVec>;
  using CVecRef = Eigen::Ref<const Vec>;

  NlpProblem() = default;
  NlpProblem(const NlpProblem&) = default;
  NlpProblem& operator=(const NlpProblem&) = default;
  virtual ~NlpProblem() = default;

  [[nodiscard]] virtual int num_variables() const = 0;
  [[nodiscard]] virtual int num_constraints() const = 0;
  /// Variable and constraint bounds (use +-kInf for none; equal bounds make an equality).
  virtual void bounds(VecRef w_lb, VecRef w_ub, VecRef g_lb, VecRef g_ub) const = 0;
  virtual void initial_guess(VecRef w0) const = 0;

  [[nodiscard]] virtual double objective(const CVecRef& w) = 0;
  virtual void gradient(const CVecRef& w, VecRef grad) = 0;
  virtual void constraints(const CVecRef& w, VecRef g) = 0;

  /// Constraint Jacobian in triplet form with a structure fixed for the problem's life.
  [[nodiscard]] virtual int jacobian_nonzeros() const = 0;
  virtual void jacobian_structure(IVecRef rows, IVecRef cols) const = 0;
  virtual void jacobian_values(const CVecRef& w, VecRef values) = 0;

  /// Optional Hessian of the Lagrangian  sigma * H_f + sum_i lambda_i H_gi  (lower triangle,
  /// triplets). A problem that returns -1 here lets the solver use a quasi-Newton Hessian.
  [[nodiscard]] virtual int hessian_nonzeros() const { return -1; }
  virtual void hessian_structure(IVecRef /*rows*/, IVecRef /*cols*/) const {}
  virtual void hessian_values(const CVecRef& /*w*/, double /*sigma*/, const CVecRef& /*lambda*/,
                              VecRef /*values*/) {}
};

}  // namespace sightline
