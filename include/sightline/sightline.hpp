#pragma once
// Umbrella header: everything a Sightline user needs.

#include "sightline/config.hpp"
#include "sightline/version.hpp"

#include "sightline/core/camera.hpp"
#include "sightline/core/environment.hpp"
#include "sightline/core/error.hpp"
#include "sightline/core/projection.hpp"
#include "sightline/core/types.hpp"

#include "sightline/models/dynamics_model.hpp"
#include "sightline/models/quadrotor_model.hpp"
#include "sightline/models/rk4.hpp"

#include "sightline/costs/action_cost.hpp"
#include "sightline/costs/autodiff_cost.hpp"
#include "sightline/costs/avoidance_cost.hpp"
#include "sightline/costs/cost_term.hpp"
#include "sightline/costs/navigation_cost.hpp"
#include "sightline/costs/perception_cost.hpp"
#include "sightline/costs/tracking_cost.hpp"

#include "sightline/constraints/field_of_view.hpp"
#include "sightline/constraints/obstacle_distance.hpp"
#include "sightline/constraints/path_constraint.hpp"

#include "sightline/diff/derivative_checker.hpp"

#include "sightline/ocp/curvature.hpp"
#include "sightline/ocp/gauss_newton.hpp"
#include "sightline/ocp/ocp.hpp"
#include "sightline/ocp/paper_problem.hpp"

#include "sightline/solvers/condensing.hpp"
#include "sightline/solvers/dense_qp.hpp"
#include "sightline/solvers/nlp_problem.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"
#include "sightline/solvers/rti_solver.hpp"
#include "sightline/solvers/shooting_solver.hpp"
#include "sightline/solvers/sqp_solver.hpp"
#include "sightline/solvers/solver_status.hpp"
#if SIGHTLINE_HAS_IPOPT
#include "sightline/solvers/ipopt_solver.hpp"
#endif

#include "sightline/sim/attitude_controller.hpp"
#include "sightline/sim/multirotor_plant.hpp"
