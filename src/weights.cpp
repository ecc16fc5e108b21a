// Weight-matrix validation and square roots (costs/cost_term.hpp): the eigensolver lives in this
// one translation unit instead of every one that includes a cost term.
#include <algorithm>
#include <string_view>

#include <Eigen/Eigenvalues>
#include <fmt/format.h>

#include "sightline/costs/cost_term.hpp"

namespace sightline::detail {

Eigen::MatrixXd weight_sqrt(std::string_view field, const Eigen::Ref<const Eigen::MatrixXd>& W) {
  check::finite(field, W);
  const double scale = std::max(1.0, W.cwiseAbs().maxCoeff());
  Eigen::Index i = 0, j = 0;
  if ((W - W.transpose()).cwiseAbs().maxCoeff(&i, &j) > 1e-12 * scale)
    throw InvalidArgument(fmt::format("{}({}, {})", field, i, j), fmt::format("{}", W(i, j)),
                          fmt::format("must be symmetric, but entry ({}, {}) is {}", j, i, W(j, i)));
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(W);
  const double lmin = es.eigenvalues().minCoeff();
  if (lmin < -1e-12 * scale)
    throw InvalidArgument(field, "(matrix)",
                          fmt::format("must be positive semidefinite (smallest eigenvalue {})", lmin));
  const Eigen::VectorXd root = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return es.eigenvectors() * root.asDiagonal() * es.eigenvectors().transpose();
}

}  // namespace sightline::detail
