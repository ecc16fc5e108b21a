#pragma once
// Pinhole camera rigidly mounted on the body: T_BC = (p_BC, R_BC). Camera frame: z along the
// optical axis, x to the image right, y to the image bottom.

#include <cmath>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"

namespace sightline {

/// R_BC of a forward-looking camera pitched down by `pitch` [rad] about the body y axis
/// (body: x forward, y left, z up).
inline Matrix3 forward_camera_rotation(double pitch) {
  Matrix3 base;  // columns: camera x, y, z axes in the body frame when level
  base << 0, 0, 1,  //
      -1, 0, 0,     //
      0, -1, 0;
  const double c = std::cos(pitch), s = std::sin(pitch);
  Matrix3 ry;
  ry << c, 0, s,  //
      0, 1, 0,    //
      -s, 0, c;
  return ry * base;
}

/// Intrinsics and extrinsics. Defaults: the reference implementation's camera.
struct CameraParams {
  double fx = 448.1;   ///< focal length along image columns f_x [px]
  double fy = 448.1;   ///< focal length along image rows f_y [px]
  double cols = 752;   ///< image width f_c [px]
  double rows = 480;   ///< image height f_r [px]
  double cx = 376.5;   ///< principal point column [px] (only for converting to raw pixels)
  double cy = 240.5;   ///< principal point row [px]
  Vector3 p_BC{0.1, 0.055, -0.05};               ///< camera position in the body frame [m]
  Matrix3 R_BC = forward_camera_rotation(0.21);  ///< camera orientation in the body frame

  void validate() const {
    check::positive("CameraParams.fx", fx);
    check::positive("CameraParams.fy", fy);
    check::positive("CameraParams.cols", cols);
    check::positive("CameraParams.rows", rows);
    check::finite("CameraParams.cx", cx);
    check::finite("CameraParams.cy", cy);
    check::finite("CameraParams.p_BC", p_BC);
    check::finite("CameraParams.R_BC", R_BC);
    const double ortho = (R_BC.transpose() * R_BC - Matrix3::Identity()).cwiseAbs().maxCoeff();
    if (ortho > 1e-9 || R_BC.determinant() < 0.0)
      throw InvalidArgument("CameraParams.R_BC",
                            fmt::format("(orthogonality error {:.3g}, determinant {:.3g})", ortho, R_BC.determinant()),
                            "must be a rotation matrix");
  }
};

}  // namespace sightline
