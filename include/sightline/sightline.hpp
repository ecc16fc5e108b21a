#pragma once
// Umbrella header: everything a Sightline user needs.

#include "sightline/config.hpp"
#include "sightline/version.hpp"

#include "sightline/core/camera.hpp"
#include "sightline/core/environment.hpp"
#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"

#include "sightline/models/quadrotor_model.hpp"
#include "sightline/models/rk4.hpp"

#include "sightline/costs/action_cost.hpp"
#include "sightline/costs/autodiff_cost.hpp"
#include "sightline/costs/avoidance_cost.hpp"
#include "sightline/costs/cost_term.hpp"
#include "sightline/costs/navigation_cost.hpp"
#include "sightline/costs/perception_cost.hpp"

#include "sightline/constraints/obstacle_constraint.hpp"

#include "sightline/diff/derivative_checker.hpp"
