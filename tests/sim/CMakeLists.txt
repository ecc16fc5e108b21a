# Tests for include/sightline/sim/
sightline_add_test(test_multirotor_plant test_multirotor_plant.cpp)
sightline_add_test(test_attitude_controller test_attitude_controller.cpp)
# Scenario files: defaults, the shipped paper.yaml, bad files named by key, round trip.
sightline_add_test(test_scenario test_scenario.cpp)
target_compile_definitions(test_scenario PRIVATE SIGHTLINE_SCENARIO_DIR="${PROJECT_SOURCE_DIR}/examples/scenarios")
# The random scene sampler: per-seed determinism, its constraints over 500 seeds, bad settings
# named, the round trip; a random-scene flight flies, logs and replays its scene; a small campaign.
sightline_add_test(test_scene_sampler test_scene_sampler.cpp)
# The collision body: the firefly's clearances against its sampled surface, the sphere's.
sightline_add_test(test_collision_body test_collision_body.cpp)
# The closed-loop flight loop and its metrics (a few seconds of simulated flight).
sightline_add_test(test_flight test_flight.cpp)
# Controllers other than the default through the same loop: a user's PD controller, the NMPC
# on the paper's problem with an extra term, campaigns through a factory.
sightline_add_test(test_controller test_controller.cpp)
# A campaign of 20 short flights on 1 and 2 threads: identical results (well under 60 s); and
# 200 flights of the paper scene whose failure counts must stay within the measured ones.
sightline_add_test(test_campaign test_campaign.cpp LABELS campaign)
# The fault-injection soak, 20k steps (the 10^6-step run is examples/sightline_soak).
sightline_add_test(test_soak test_soak.cpp LABELS soak)
# Bitwise-identical commands across runs, solver instances and threads.
sightline_add_test(test_determinism test_determinism.cpp)
# The replay page's writer: plans recorded, markers filled in, bad input named (the page in a
# browser: example.replay_browser, label "browser").
sightline_add_test(test_replay test_replay.cpp)
# The closed attitude loop identified from step responses (first- and second-order fits), the
# scenario's attitude_model in the NMPC, and the plan-tracking error.
sightline_add_test(test_attitude_identification test_attitude_identification.cpp)
target_compile_definitions(test_attitude_identification PRIVATE
                           SIGHTLINE_SCENARIO_DIR="${PROJECT_SOURCE_DIR}/examples/scenarios")
# The emergency re-solves: multi-start on a constructed saddle, the ranking, the RTI continuing,
# no allocation, bad settings, flights counting them and unchanged when off.
sightline_add_test(test_emergency test_emergency.cpp)
