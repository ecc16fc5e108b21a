# Sightline scenario (docs/experiments.md). Keys left out keep the built-in defaults.
name: paper
seed: 1                          # base seed of goals, spawns and noise
vehicle:                         # the plant: RotorS firefly hexarotor
  mass: 1.5435                   # [kg]
  inertia: [0.0347563, 0.0458929, 0.0977]  # [kg m^2] about body x, y, z
  arm_length: 0.215              # [m]
  rotor0_angle: 0.5235987755982988  # [rad] azimuth of rotor 0
  thrust_constant: 8.54858e-06   # [N/(rad/s)^2]
  moment_constant: 0.016         # [m]
  max_rotor_speed: 838           # [rad/s]
  motor_time_constant_up: 0.0125  # [s]
  motor_time_constant_down: 0.025  # [s]
  collision_body: firefly        # failure test: firefly (the RotorS model) or sphere
  body_radius: 0.32              # [m] collision sphere
  start: [1, 0, 0.1]             # [m] hover start
  start_yaw: 0                   # [rad]
  attitude:                      # low-level PD attitude controller
    command_gain: 1.1            # [-]
    roll_pitch_kp: 200           # [1/s^2]
    roll_pitch_kd: 30            # [1/s]
    yaw_rate_kp: 3               # [1/s]
camera:
  fx: 448.1                      # [px]
  fy: 448.1                      # [px]
  cols: 752                      # [px]
  rows: 480                      # [px]
  cx: 376.5                      # [px]
  cy: 240.5                      # [px]
  p_BC: [0.1, 0.055, -0.05]      # [m] camera in the body frame
  pitch: 0.21                    # [rad] downward pitch
target:
  position: [10, 0, 1]           # [m]
  size: 0.81                     # [m]
volume:                          # the start and every goal lie inside
  min: [-50, -50, 0]             # [m]
  max: [50, 50, 10]              # [m]
scene:                           # where the boxes come from
  sampler: fixed                 # fixed: the obstacles list; random: drawn per flight from its seed
  poles: 2                       # random: poles standing on the ground
  bars: 2                        # random: horizontal bars along x or y
  boxes: 0                       # random: boxes
  pole_width: [0.1, 0.2]         # [m] [min, max]
  pole_height: [3, 4.5]          # [m] [min, max]
  bar_thickness: [0.1, 0.2]      # [m] [min, max]
  bar_length: [2, 3]             # [m] [min, max]
  box_size: [0.3, 0.8]           # [m] [min, max] of each edge
  target_margin: 1               # [m] boxes at least this far from the target
  min_gap: 0                     # [m] between boxes; 0: no overlap
  min_free_fraction: 0.25        # [-] of the goal ranges clear by goals.obstacle_margin
obstacles:                       # boxes: centre and full extents [m]
  - {name: pole_left, center: [1, 0.45, 2], size: [0.15, 0.15, 4]}
  - {name: pole_right, center: [2, -0.45, 2], size: [0.15, 0.15, 4]}
  - {name: bar_low, center: [1.5, 0, 2.6], size: [0.15, 3, 0.15]}
  - {name: bar_high, center: [1.5, 0, 3.7], size: [0.15, 3, 0.15]}
goals:                           # height and yaw of every goal face the target
  list: []                       # [m] (x, y) goals; empty: random sampler
  count: 1                       # random goals per flight
  x_range: [-5, 5]               # [m]
  y_range: [-3, 3]               # [m]
  obstacle_margin: 0.5           # [m] samples nearer a box are redrawn
  start_at_random_goal: true     # hover-to-hover from one more sampled goal
  period: 10                     # [s] per goal
  reach_tolerance: 0.3           # [m]
dynamic_obstacle:                # a cube on the planned path, placed at each new goal, shown after delay
  enabled: false
  delay: 0.2                     # [s] after the new goal
  speed: 0.4                     # [m/s]
  direction: per_axis            # sphere, per_axis or towards_vehicle
  size: 0.2                      # [m] cube edge
  lead_time: 2                   # [s] along the planned path
  jump_fraction: 0.25            # [-] of the goal jump, towards the new goal
  placement: at_goal             # at_goal or at_appearance: when the plan gives the spawn point
  min_appear_distance: 1         # [m] cube surface to vehicle centre when it appears
  jitter: 0.15                   # [m] per axis
  min_goal_jump: 0               # [m]
  weight: 50                     # avoidance-cost weight
noise:                           # standard deviations
  position: 0                    # [m]
  velocity: 0                    # [m/s]
  attitude: 0                    # [rad]
  obstacle: 0.02                 # [m] detections
controller:
  horizon: 10                    # N
  dt: 0.2                        # [s]
  control_period: 0.01           # [s]
  iterations_per_step: 1         # 1: one RTI
  compute_delay: 0               # [s] measurement to command
  delay_compensation: false      # predict the state over compute_delay
  q_stage: [100, 100, 100, 100, 100, 100, 100, 100, 100]
  q_terminal: [100, 100, 100, 100, 100, 100, 100, 100, 100]
  r_input: [0, 100, 100, 100]    # (t, roll, pitch, yaw rate)
  perception_h: 7.49             # [1/px]
  perception_h_terminal: 0.3745  # [1/px]
  u_lb: [5, -0.45, -0.45, -1]
  u_ub: [20, 0.45, 0.45, 1]
  obstacle_mode: soft            # off, hard or soft
  obstacle_penalty: {l1: 3000, l2: 300}
  obstacle_sweep: true           # rows bound the closest approach between nodes
  speed_margin: 0                # [s] rows bound d'Wd this far ahead at its closing rate; 0 = off
  avoidance_shape: inverse       # inverse (w/q) or inverse_squared (w/q^2)
  d_min: 1                       # d'Wd >= d_min
  static_weight: 5               # avoidance-cost weight of each box
  shaping: {box_scale: 1.7320508075688772, body_radius: 0.32, body_aspect: 0.5, uncertainty_gain: 3, velocity_time: 0.5}
  attitude_model: {tau_roll: 0.15, tau_pitch: 0.15, k_roll: 1.1, k_pitch: 1.1}  # [s], [-]
  solver:
    tolerance: 1e-06             # SQP: infeasibility and reduced gradient
    hessian: exact               # SQP: exact or gauss_newton
    time_budget_us: 0            # [us] per control step; 0 = none
    ipopt_fallback: false        # Ipopt on the full NLP when a QP fails
    ipopt_fallback_budget_s: 0.004  # [s] its CPU time
    state_limit: 1000000         # an estimate entry beyond it is invalid input
    qp_factorization: riccati    # riccati or dense (the condensed QP's)
    qp_method: automatic         # automatic, condensed or stagewise
  emergency:                     # multi-start SQP re-solves when an obstacle appears or the plan is in its margin
    enabled: false               # off: one RTI every step
    guesses: 6                   # the first n of current, left, right, over, under, brake
    max_iterations: 10           # SQP iterations per start
    on_margin: true              # also when the plan is inside an obstacle's d_min
    offset: 0.8                  # [m] the bent starts' offset at the obstacle
    brake_time: 0.5              # [s] the braking start's velocity time constant
    feasibility_tolerance: 0.0001  # slack, defect and row violation of a feasible result
    time_budget_us: 0            # [us] wall-clock guard per step; 0 = none (deterministic)
durations:
  plant_dt: 0.001                # [s]
  planning_window: 0.5           # [s]
  emergency_window: 0.5          # [s]
