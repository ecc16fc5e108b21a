# The paper-like spawner (issue 29, item 6a): the reference's rule for the moving cube (the
# plan's position 2 s ahead, plus a quarter of the goal jump, plus jitter), read from the plan
# when the cube appears instead of when the goal is given, so that it lands on the path being
# flown whatever the delay. Everything else is the default scenario's.
#   sightline_campaign --table 1 -s examples/scenarios/paper_like_spawner.yaml
dynamic_obstacle:
  placement: at_appearance
