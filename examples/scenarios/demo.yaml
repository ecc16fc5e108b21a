# Sightline demo scenario (`bash cmake/quickstart.sh demo`; docs/experiments.md, "The demo"):
# the paper's scene (paper.yaml: two poles, two bars, the target at (10, 0, 1)) flown in 16 s.
# The vehicle starts in front of the poles, flies through the gap between them and between the
# bars to a goal behind them, and back to one beside them; at each new goal a moving cube
# appears on its planned path, heading for it, and it evades while the camera keeps the target
# in view. Keys left out keep the built-in (paper.yaml) values.
name: demo
seed: 1
vehicle:
  start: [-2, 0, 3.4]            # [m] hover start, in front of the poles (x = 1 and 2)
goals:
  list: [[4, 0], [-1.5, -1.2]]   # [m] behind the poles and bars, then back beside them
  start_at_random_goal: false    # start at vehicle.start
  period: 8                      # [s] per goal: 16 s in all
dynamic_obstacle:
  enabled: true
  delay: 0.3                     # [s] after each new goal
  speed: 0.4                     # [m/s]
  direction: towards_vehicle     # straight at the vehicle: in the way of the flight
