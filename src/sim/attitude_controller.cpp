// AttitudeController's constructor (sim/attitude_controller.hpp): the allocation's
// pseudo-inverse through Eigen's full-pivoting LU, instantiated here once instead of in every
// unit that includes the simulation headers.
#include "sightline/sim/attitude_controller.hpp"

#include <Eigen/LU>

namespace sightline {

AttitudeController::AttitudeController(const MultirotorParams& vehicle, const AttitudeControllerParams& params)
    : vehicle_(vehicle), params_(params) {
  vehicle_.validate();
  params_.validate();
  allocation_ = vehicle_.allocation_matrix();
  // A^+ = A^T (A A^T)^-1: the minimum-norm squared speeds for a wrench, computed once.
  const Matrix<4, 4> aat = allocation_ * allocation_.transpose();
  Eigen::FullPivLU<Matrix<4, 4>> lu(aat);
  if (lu.rank() < 4)
    throw InvalidArgument("AttitudeController.vehicle", "(rotor geometry)",
                          "allocation matrix must have full row rank");
  allocation_pinv_ = allocation_.transpose() * lu.inverse();
}

}  // namespace sightline
