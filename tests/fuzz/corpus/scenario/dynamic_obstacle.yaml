# Seed: goals from a list, a dynamic obstacle aimed at the vehicle, noise, hard obstacle rows.
name: dynamic
seed: 18446744073709551615
goals: {list: [[2, 1], [-3, -2.5]], period: 4, reach_tolerance: 0.2}
dynamic_obstacle: {enabled: true, delay: 0.5, speed: 1.5, direction: towards_vehicle, size: 0.3}
noise: {position: 0.01, velocity: 0.02, attitude: 0.005, obstacle: 0.05}
controller:
  horizon: 20
  dt: 0.1
  iterations_per_step: 3
  obstacle_mode: hard
  shaping: {box_scale: 1.5, body_radius: 0.3, uncertainty_gain: 2, velocity_time: 0.25}
durations: {plant_dt: 0.002, planning_window: 1, emergency_window: 0.25}
