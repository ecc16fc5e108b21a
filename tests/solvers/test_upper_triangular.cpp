// upper_triangular.hpp against Eigen's triangularView on the same data: every size from 0 to
// 50 (so each remainder of the four-column passes), U a block of a larger matrix (outer
// stride > n), and NaN below the diagonal, which the kernels must never read; the solves
// with and without the diagonal's reciprocals.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <limits>

#include <Eigen/Core>

#include "sightline/solvers/upper_triangular.hpp"

namespace sightline {
namespace {

// A well-conditioned upper triangle (unit-sized off-diagonal entries over a diagonal in
// [1, 2]) inside an (n + 3) x (n + 3) matrix, NaN below its diagonal and around it.
Eigen::MatrixXd storage(int n, unsigned seed) {
  std::srand(seed);
  Eigen::MatrixXd S = Eigen::MatrixXd::Constant(n + 3, n + 3, std::numeric_limits<double>::quiet_NaN());
  const Eigen::MatrixXd R = Eigen::MatrixXd::Random(n, n);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < j; ++i) S(1 + i, 2 + j) = R(i, j) / std::sqrt(static_cast<double>(n));
    S(1 + j, 2 + j) = 1.5 + 0.5 * R(j, j);
  }
  return S;
}

TEST(UpperTriangular, AgreesWithEigenAtEverySize) {
  for (int n = 0; n <= 50; ++n) {
    const Eigen::MatrixXd S = storage(n, 17U + static_cast<unsigned>(n));
    const auto U = S.block(1, 2, n, n);
    Eigen::MatrixXd Uclean = Eigen::MatrixXd::Zero(n, n);  // the reference: upper part only
    Uclean.triangularView<Eigen::Upper>() = U.triangularView<Eigen::Upper>();
    const Eigen::VectorXd b = Eigen::VectorXd::Random(n);
    const double tol = 1e-13 * (1.0 + b.lpNorm<Eigen::Infinity>());

    Eigen::VectorXd x = b;
    upper_triangular::solve_in_place(U, x);
    const Eigen::VectorXd x_ref = Uclean.triangularView<Eigen::Upper>().solve(b);
    EXPECT_LE((x - x_ref).lpNorm<Eigen::Infinity>(), tol * (1.0 + x_ref.lpNorm<Eigen::Infinity>())) << "n " << n;

    Eigen::VectorXd y = b;
    upper_triangular::transposed_solve_in_place(U, y);
    const Eigen::VectorXd y_ref = Uclean.transpose().triangularView<Eigen::Lower>().solve(b);
    EXPECT_LE((y - y_ref).lpNorm<Eigen::Infinity>(), tol * (1.0 + y_ref.lpNorm<Eigen::Infinity>())) << "n " << n;

    // With the diagonal's reciprocals given: the same solves, each x_k by a product.
    const Eigen::VectorXd dinv = Uclean.diagonal().cwiseInverse();
    Eigen::VectorXd xd = b, yd = b;
    upper_triangular::solve_in_place(U, dinv, xd);
    upper_triangular::transposed_solve_in_place(U, dinv, yd);
    EXPECT_LE((xd - x_ref).lpNorm<Eigen::Infinity>(), tol * (1.0 + x_ref.lpNorm<Eigen::Infinity>())) << "n " << n;
    EXPECT_LE((yd - y_ref).lpNorm<Eigen::Infinity>(), tol * (1.0 + y_ref.lpNorm<Eigen::Infinity>())) << "n " << n;

    Eigen::VectorXd p(n), q(n);
    upper_triangular::times(U, b, p);
    upper_triangular::transposed_times(U, b, q);
    EXPECT_LE((p - Uclean * b).lpNorm<Eigen::Infinity>(), tol) << "n " << n;
    EXPECT_LE((q - Uclean.transpose() * b).lpNorm<Eigen::Infinity>(), tol) << "n " << n;
    EXPECT_TRUE(x.allFinite() && y.allFinite() && p.allFinite() && q.allFinite()) << "n " << n;
  }
}

TEST(UpperTriangular, SolvesUndoProducts) {
  // On segments of larger vectors, as the QP calls them: U^-1 (U b) = b, U'^-1 (U' b) = b.
  const int n = 43;
  const Eigen::MatrixXd S = storage(n, 5U);
  const auto U = S.block(1, 2, n, n);
  Eigen::VectorXd big = Eigen::VectorXd::Random(n + 5);
  const Eigen::VectorXd b = big.segment(2, n);
  upper_triangular::times(U, b, big.segment(2, n));
  upper_triangular::solve_in_place(U, big.segment(2, n));
  EXPECT_LE((big.segment(2, n) - b).lpNorm<Eigen::Infinity>(), 1e-13);
  upper_triangular::transposed_times(U, b, big.segment(2, n));
  upper_triangular::transposed_solve_in_place(U, big.segment(2, n));
  EXPECT_LE((big.segment(2, n) - b).lpNorm<Eigen::Infinity>(), 1e-13);
}

}  // namespace
}  // namespace sightline
