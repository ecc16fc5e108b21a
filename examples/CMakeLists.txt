# Examples: compiled programs that the docs link to, so that none of them can rot.

# sightline_add_example(<name> <source>): one example program against the library, built with
# the project's warning policy.
function(sightline_add_example name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE Sightline::sightline)
  sightline_set_warnings(${name})
endfunction()

# A user-defined cost term through AutoDiffCost, checked by the derivative checker.
sightline_add_example(sightline_custom_cost custom_cost.cpp)

# A problem of the user's own: another model, library and user-written costs, a keep-out
# constraint, solved by the RTI and flown in closed loop.
sightline_add_example(sightline_custom_problem custom_problem.cpp)

# The closed-loop demo that `bash cmake/quickstart.sh demo` builds and runs.
sightline_add_example(sightline_quickstart quickstart.cpp)

if(SIGHTLINE_BUILD_TESTS AND (NOT DEFINED BUILD_TESTING OR BUILD_TESTING))
  # Exits non-zero when a derivative check fails.
  add_test(NAME example.custom_cost COMMAND sightline_custom_cost)
  set_tests_properties(example.custom_cost PROPERTIES LABELS "example")
  # Exits non-zero when the goal is missed, a disc entered or a step not solved.
  add_test(NAME example.custom_problem COMMAND sightline_custom_problem)
  set_tests_properties(example.custom_problem PROPERTIES LABELS "example")
  # The demo flight: exits non-zero if the goal is missed or a step did not solve.
  add_test(NAME example.quickstart COMMAND sightline_quickstart)
  set_tests_properties(example.quickstart PROPERTIES LABELS "example")
endif()

# ---- Closed-loop tools (issue 4): one flight, and campaigns for the paper's tables ----
find_package(CLI11 REQUIRED)
sightline_add_example(sightline_fly sightline_fly.cpp)
target_link_libraries(sightline_fly PRIVATE CLI11::CLI11)
target_compile_definitions(sightline_fly PRIVATE SIGHTLINE_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot_flight.py")
sightline_add_example(sightline_campaign sightline_campaign.cpp)
target_link_libraries(sightline_campaign PRIVATE CLI11::CLI11)
target_compile_definitions(sightline_campaign PRIVATE SIGHTLINE_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot_flight.py")
# Identification of the closed attitude loop (issue 29, item 2), and the plan-tracking error.
sightline_add_example(sightline_identify_attitude identify_attitude.cpp)
target_link_libraries(sightline_identify_attitude PRIVATE CLI11::CLI11)
sightline_add_example(sightline_plan_tracking plan_tracking.cpp)
target_link_libraries(sightline_plan_tracking PRIVATE CLI11::CLI11)
if(SIGHTLINE_BUILD_TESTS AND (NOT DEFINED BUILD_TESTING OR BUILD_TESTING))
  add_test(NAME example.identify_attitude COMMAND sightline_identify_attitude
           --yaml ${CMAKE_CURRENT_BINARY_DIR}/identified_attitude.yaml)
  set_tests_properties(example.identify_attitude PROPERTIES LABELS "example"
                       PASS_REGULAR_EXPRESSION "attitude_model: \\{tau_roll: [0-9.]+, tau_pitch")
  add_test(NAME example.plan_tracking COMMAND sightline_plan_tracking -n 1 --lookahead 0.2)
  set_tests_properties(example.plan_tracking PROPERTIES LABELS "example"
                       PASS_REGULAR_EXPRESSION "\\| paper \\| 0 \\| 0\\.[0-9]+")
endif()
if(SIGHTLINE_BUILD_TESTS AND (NOT DEFINED BUILD_TESTING OR BUILD_TESTING))
  # One flight of the default scenario, CSV and summary only (plots need matplotlib).
  add_test(NAME example.fly COMMAND sightline_fly --no-plots -o ${CMAKE_CURRENT_BINARY_DIR}/fly_test)
  add_test(NAME example.fly_help COMMAND sightline_fly --help)
  add_test(NAME example.campaign_help COMMAND sightline_campaign --help)
  set_tests_properties(example.fly example.fly_help example.campaign_help PROPERTIES LABELS "example")
  # --merge of a file flown for another table: an error naming the line, not a crash (a
  # segfault before) or Table I's rows printed as another table's.
  set(merge_dir ${CMAKE_CURRENT_BINARY_DIR}/merge_test)
  add_test(NAME example.campaign_merge_source
           COMMAND sightline_campaign --table 1 -n 1 -j 2 -q -o ${merge_dir}/table1)
  set_tests_properties(example.campaign_merge_source PROPERTIES LABELS "example" FIXTURES_SETUP sl_merge)
  add_test(NAME example.campaign_merge_same_table
           COMMAND sightline_campaign --table 1 --merge ${merge_dir}/table1/flights.csv -q -o ${merge_dir}/same)
  add_test(NAME example.campaign_merge_without_table
           COMMAND sightline_campaign --merge ${merge_dir}/table1/flights.csv -q -o ${merge_dir}/none)
  add_test(NAME example.campaign_merge_other_table
           COMMAND sightline_campaign --table 2 --merge ${merge_dir}/table1/flights.csv -q -o ${merge_dir}/other)
  set_tests_properties(example.campaign_merge_same_table example.campaign_merge_without_table
                       example.campaign_merge_other_table PROPERTIES LABELS "example" FIXTURES_REQUIRED sl_merge)
  set_tests_properties(example.campaign_merge_same_table PROPERTIES PASS_REGULAR_EXPRESSION "wrote .*flights.csv")
  set_tests_properties(example.campaign_merge_without_table PROPERTIES
                       PASS_REGULAR_EXPRESSION "flights.csv:2: row 0 is 'static', but this table's row 0 is 'paper'")
  # A row beyond the table (the case that indexed out of range).
  file(WRITE ${merge_dir}/far_row.csv
       "row,label,flight,seed,failed,failure,failure_time,steps,goals_reached,goals_given,avg_pixel_error,"
       "max_pixel_error,avg_torque,avg_thrust_g,min_clearance,fallbacks,failed_qps\n"
       "3,paper,0,1,0,none,0.000,1000,1,1,1,1,0.1,1,1,0,0\n")
  add_test(NAME example.campaign_merge_far_row
           COMMAND sightline_campaign --merge ${merge_dir}/far_row.csv -q -o ${merge_dir}/far)
  set_tests_properties(example.campaign_merge_far_row PROPERTIES LABELS "example"
                       PASS_REGULAR_EXPRESSION "far_row.csv:2: row 3 is outside this table's 1 row")
  set_tests_properties(example.campaign_merge_other_table PROPERTIES
                       PASS_REGULAR_EXPRESSION "flights.csv:2: row 0 is '.*', but this table's row 0 is 'dynamic")
  # --merge with a scenario of another scene (ended in std::bad_alloc before).
  add_test(NAME example.campaign_merge_with_scenario
           COMMAND ${CMAKE_COMMAND} -DEXIT=3 "-DREGEX=flights.csv:2: row 0 is 'static', but this table's row 0 is 'paper'"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake -- $<TARGET_FILE:sightline_campaign>
                   --merge ${merge_dir}/table1/flights.csv -s ${CMAKE_CURRENT_SOURCE_DIR}/scenarios/paper.yaml -q
                   -o ${merge_dir}/with_scenario)
  set_tests_properties(example.campaign_merge_with_scenario PROPERTIES LABELS "example" FIXTURES_REQUIRED sl_merge)
  # A one-row campaign of the scenario merged as Table I: its 'paper' row is not Table I's
  # 'static' row (it was tabled as "static" beside the paper's static numbers).
  add_test(NAME example.campaign_merge_source_one_row
           COMMAND sightline_campaign -n 1 -j 1 -q -o ${merge_dir}/one_row)
  set_tests_properties(example.campaign_merge_source_one_row PROPERTIES LABELS "example" FIXTURES_SETUP sl_merge_one)
  add_test(NAME example.campaign_merge_one_row_as_table1
           COMMAND ${CMAKE_COMMAND} -DEXIT=3 "-DREGEX=flights.csv:2: row 0 is 'paper', but this table's row 0 is 'static'"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake -- $<TARGET_FILE:sightline_campaign> --table 1
                   --merge ${merge_dir}/one_row/flights.csv -q -o ${merge_dir}/one_row_as_table1)
  set_tests_properties(example.campaign_merge_one_row_as_table1 PROPERTIES LABELS "example"
                       FIXTURES_REQUIRED sl_merge_one)
  # Every failed flight of a campaign is listed in failures.md with the command that flies it
  # again (issue 26, item 5): each listed command is run and must fail with the listed reason
  # at the listed time. Table I's rows replay through --dynamic-delay on scenario.yaml, Table
  # II's through row_K.yaml (sightline_fly has no flag for the direction rule). The default
  # configuration fails too seldom for a short test, so these fly the first version's (the
  # sphere body, obstacle_penalty 1e3/1e2): 20 flights per row fail 7 and 8 times on the fixed
  # seeds, seconds in all.
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_first_version.yaml
       "vehicle: {collision_body: sphere}\ncontroller: {obstacle_penalty: {l1: 1000, l2: 100}}\n")
  foreach(table IN ITEMS 1 2)
    add_test(NAME example.campaign_failures_replay_table${table}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/campaign_replay_test.sh $<TARGET_FILE:sightline_campaign>
                     ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay${table} 5 --table ${table} -n 20 -j 2
                     -s ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_first_version.yaml)
    set_tests_properties(example.campaign_failures_replay_table${table} PROPERTIES LABELS "example;campaign"
                         TIMEOUT 300)
  endforeach()
  # A random scene (scene.sampler random) draws each flight's boxes from its seed: failures.md's
  # commands fly the campaign's scenario.yaml with the seed, so they must draw the same scene
  # and fail the same way. The first version's configuration again, for failures in seconds
  # (20 flights per row with one box added fail 10 times on the fixed seeds).
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_random_scene.yaml
       "vehicle: {collision_body: sphere}\ncontroller: {obstacle_penalty: {l1: 1000, l2: 100}}\n"
       "scene: {sampler: random, boxes: 1}\nobstacles: []\n")
  add_test(NAME example.campaign_failures_replay_random_scene
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/campaign_replay_test.sh $<TARGET_FILE:sightline_campaign>
                   ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_random 5 --table 1 -n 20 -j 2
                   -s ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_random_scene.yaml)
  set_tests_properties(example.campaign_failures_replay_random_scene PROPERTIES LABELS "example;campaign"
                       TIMEOUT 300)
  # ... and its table.md says so, with the sampler's settings, instead of listing boxes.
  add_test(NAME example.campaign_table_names_random_scenes
           COMMAND sightline_campaign -s ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_random_scene.yaml -n 1 -q
                   -o ${CMAKE_CURRENT_BINARY_DIR}/campaign_random_scene)
  set_tests_properties(example.campaign_table_names_random_scenes PROPERTIES LABELS "example;campaign"
    PASS_REGULAR_EXPRESSION "Scene: paper \\(random scenes \\(2 poles 0.1-0.2 x 3-4.5 m, 2 bars 0.1-0.2 x 2-3 m, 1 boxes 0.3-0.8 m; 1 m from the target"
    FAIL_REGULAR_EXPRESSION "paper scene|box\\(es\\)")
  # table.md names the scene and the spawner, and says "paper scene" only of the paper's boxes
  # and target: a scene named "paper" with a box moved is not, whatever its name; the paper's
  # boxes under another name are.
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/moved_pole.yaml
       "name: paper\nobstacles:\n  - {name: pole_left, center: [1, 0.5, 2], size: [0.15, 0.15, 4]}\n"
       "dynamic_obstacle: {enabled: true, direction: towards_vehicle}\n")
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/renamed_paper.yaml "name: renamed\n")
  add_test(NAME example.campaign_table_names_scene_of_its_own
           COMMAND sightline_campaign -s ${CMAKE_CURRENT_BINARY_DIR}/moved_pole.yaml -n 1 -q
                   -o ${CMAKE_CURRENT_BINARY_DIR}/campaign_moved_pole)
  set_tests_properties(example.campaign_table_names_scene_of_its_own PROPERTIES LABELS "example;campaign"
    PASS_REGULAR_EXPRESSION "Scene: paper \\(a scene of its own: 1 box\\(es\\), target at \\(10, 0, 1\\)\\)\nMoving cube: 0.2 m.*direction rule towards_vehicle"
    FAIL_REGULAR_EXPRESSION "paper scene")
  add_test(NAME example.campaign_table_names_paper_scene
           COMMAND sightline_campaign -s ${CMAKE_CURRENT_BINARY_DIR}/renamed_paper.yaml --table 1 -n 1 -q
                   -o ${CMAKE_CURRENT_BINARY_DIR}/campaign_renamed_paper)
  set_tests_properties(example.campaign_table_names_paper_scene PROPERTIES LABELS "example;campaign"
    PASS_REGULAR_EXPRESSION "Scene: renamed \\(the paper scene: 4 box\\(es\\).*\nMoving cube: 0.2 m.*direction rule per_axis")
  # The quick start's demo (examples/scenarios/demo.yaml, issue 26 item 3): succeeds, passes
  # the boxes within 1 m, keeps the target in the image, and evades a cube that was in its way
  # (flown again without the cube, its path passes the cube's centre within 0.45 m).
  add_test(NAME example.demo
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/demo_test.py $<TARGET_FILE:sightline_fly>
                   ${CMAKE_CURRENT_SOURCE_DIR}/scenarios/demo.yaml ${CMAKE_CURRENT_BINARY_DIR}/demo_test)
  set_tests_properties(example.demo PROPERTIES LABELS "example" TIMEOUT 120)
  # A flight longer than --stream-log-above streams its log and is not plotted (the threshold
  # 0 makes the default flight one).
  add_test(NAME example.fly_streamed
           COMMAND ${CMAKE_COMMAND} -DEXIT=0 "-DREGEX=not plotted: 1000 steps, more than --stream-log-above 0"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake -- $<TARGET_FILE:sightline_fly>
                   --stream-log-above 0 -o ${CMAKE_CURRENT_BINARY_DIR}/fly_streamed)
  set_tests_properties(example.fly_streamed PROPERTIES LABELS "example")
  # Progress on stderr (by default for flights of more than 100,000 steps).
  # A campaign's seeds span all 64 bits (Rng::derive): sightline_fly replays one above 2^63.
  add_test(NAME example.fly_seed_above_2_63
           COMMAND ${CMAKE_COMMAND} -DEXIT=0 "-DREGEX=seed 16334689388764525499"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake -- $<TARGET_FILE:sightline_fly> --no-plots
                   --no-replay --seed 16334689388764525499 -o ${CMAKE_CURRENT_BINARY_DIR}/fly_seed_above_2_63)
  set_tests_properties(example.fly_seed_above_2_63 PROPERTIES LABELS "example")
  add_test(NAME example.fly_progress
           COMMAND ${CMAKE_COMMAND} -DEXIT=0 "-DREGEX=sightline_fly: 10 % \\(100 of 1000 steps\\).*100 % \\(1000 of 1000 steps\\), goals reached: 1"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake -- $<TARGET_FILE:sightline_fly> --no-plots --progress
                   -o ${CMAKE_CURRENT_BINARY_DIR}/fly_progress)
  set_tests_properties(example.fly_progress PROPERTIES LABELS "example")
  # A legal tuning under which no step is solved flies, but not silently: it flew to "ok".
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/huge_perception.yaml "controller: {perception_h: 1e12}\ngoals: {period: 2}\n")
  add_test(NAME example.fly_warns_of_suspicious_tuning
           COMMAND ${CMAKE_COMMAND} -DEXIT=1
                   "-DREGEX=warning: control step 0 of the first 10 .*warning: 200 of 200 control steps \\(100.0 %\\)"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake -- $<TARGET_FILE:sightline_fly> --no-plots
                   -s ${CMAKE_CURRENT_BINARY_DIR}/huge_perception.yaml -o ${CMAKE_CURRENT_BINARY_DIR}/fly_warns)
  set_tests_properties(example.fly_warns_of_suspicious_tuning PROPERTIES LABELS "example")
  # The full tables, 500 flights per row: minutes on two cores (`ctest -L heavy`).
  foreach(table IN ITEMS 1 2)
    add_test(NAME campaign.table${table}
             COMMAND sightline_campaign --table ${table} -n 500 -q -o ${CMAKE_CURRENT_BINARY_DIR}/table${table})
    set_tests_properties(campaign.table${table} PROPERTIES LABELS "heavy" TIMEOUT 7200)
  endforeach()
  # A sharded campaign through a real Slurm (examples/slurm/): a single-node cluster started
  # from Debian's slurm-wlm and munge (installed with apt-get when missing: run as root), the
  # array and merge jobs of submit.sh, the merged table.md and flights.csv compared byte for
  # byte with an unsharded run, every daemon stopped on exit. Seconds once installed.
  add_test(NAME campaign.slurm
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm/slurm_test.sh $<TARGET_FILE:sightline_campaign>)
  set_tests_properties(campaign.slurm PROPERTIES LABELS "heavy" TIMEOUT 1800)
endif()

# ---- The flight replay in a real browser (issue 26): headless Chromium on a generated page ----
# Label "browser": the quick start installs Chromium, so CI runs it with the other tests
# (`ctest -LE heavy`); without Chromium it fails, saying so. docs/replay.md.
if(SIGHTLINE_BUILD_TESTS AND (NOT DEFINED BUILD_TESTING OR BUILD_TESTING))
  find_program(SIGHTLINE_CHROMIUM NAMES chromium chromium-browser DOC "headless browser for the replay test")
  if(NOT SIGHTLINE_CHROMIUM)
    set(SIGHTLINE_CHROMIUM chromium)  # the test then fails, naming the missing package
  endif()
  add_test(NAME example.replay_browser
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/replay_browser_test.py $<TARGET_FILE:sightline_fly>
                   ${SIGHTLINE_CHROMIUM} ${CMAKE_CURRENT_BINARY_DIR}/replay_browser
                   ${CMAKE_CURRENT_BINARY_DIR}/replay_browser.png)
  set_tests_properties(example.replay_browser PROPERTIES LABELS "browser" TIMEOUT 300)
endif()

# ---- Fault-injection soak (issue 6): 10^6 steps by default; docs/reliability.md ----
sightline_add_example(sightline_soak sightline_soak.cpp)
target_link_libraries(sightline_soak PRIVATE CLI11::CLI11)
if(SIGHTLINE_BUILD_TESTS AND (NOT DEFINED BUILD_TESTING OR BUILD_TESTING))
  add_test(NAME example.soak_help COMMAND sightline_soak --help)
  set_tests_properties(example.soak_help PROPERTIES LABELS "example")
  # A scenario file chooses what is soaked (here the condensed QP path, as the docs compare).
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/soak_condensed.yaml "controller:\n  solver:\n    qp_method: condensed\n")
  add_test(NAME example.soak_scenario
           COMMAND ${CMAKE_COMMAND} -DEXIT=0 "-DREGEX=violations \\| 0 \\|" -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake --
                   $<TARGET_FILE:sightline_soak> -n 300 --no-ipopt -s ${CMAKE_CURRENT_BINARY_DIR}/soak_condensed.yaml
                   -o ${CMAKE_CURRENT_BINARY_DIR}/soak_scenario)
  set_tests_properties(example.soak_scenario PROPERTIES LABELS "example")
endif()

# ---- Bad command-line numbers (issue 27): exit 3 with a message naming the option. Each of
# these was accepted before (a NaN ignored, -1 wrapped to 2^64 - 1 or read as "all cores", a
# shard's trailing garbage dropped) or rejected with a 309-digit range.
if(SIGHTLINE_BUILD_TESTS AND (NOT DEFINED BUILD_TESTING OR BUILD_TESTING))
  function(sightline_bad_flag name regex)
    add_test(NAME example.bad_flag.${name}
             COMMAND ${CMAKE_COMMAND} -DEXIT=3 "-DREGEX=${regex}" -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake --
                     ${ARGN})
    set_tests_properties(example.bad_flag.${name} PROPERTIES LABELS "example")
  endfunction()
  set(out ${CMAKE_CURRENT_BINARY_DIR}/bad_flag)
  sightline_bad_flag(fly_seed_negative "--seed: -1 must be >= 0" $<TARGET_FILE:sightline_fly> --no-plots -o ${out} --seed -1)
  # Seeds above 2^63 (half a campaign's flight seeds) are flown; 2^64 is not a seed.
  sightline_bad_flag(fly_seed_beyond_64_bits "--seed: 18446744073709551616 is not an integer in \\[0, 18446744073709551615\\]"
                     $<TARGET_FILE:sightline_fly> --no-plots -o ${out} --seed 18446744073709551616)
  sightline_bad_flag(fly_goals_zero "--goals: 0 must be >= 1" $<TARGET_FILE:sightline_fly> --no-plots -o ${out} --goals 0)
  sightline_bad_flag(fly_dynamic_delay_nan "--dynamic-delay: nan is not a finite number"
                     $<TARGET_FILE:sightline_fly> --no-plots -o ${out} --dynamic-delay nan)
  sightline_bad_flag(fly_dynamic_speed_nan "--dynamic-speed: nan is not a finite number"
                     $<TARGET_FILE:sightline_fly> --no-plots -o ${out} --dynamic-speed nan)
  sightline_bad_flag(fly_compute_delay_nan "--compute-delay: nan is not a finite number"
                     $<TARGET_FILE:sightline_fly> --no-plots -o ${out} --compute-delay nan)
  # An unwritable replay path: bad input, named, before anything is flown.
  sightline_bad_flag(fly_replay_unwritable "--replay: cannot write .*no_such_dir/replay.html"
                     $<TARGET_FILE:sightline_fly> --no-plots -o ${out}
                     --replay ${out}/no_such_dir/replay.html)
  sightline_bad_flag(campaign_shard_garbage "--shard 1/2x: must be K/N"
                     $<TARGET_FILE:sightline_campaign> -q -o ${out} --shard 1/2x)
  sightline_bad_flag(campaign_shard_beyond "--shard 3/2: must be K/N"
                     $<TARGET_FILE:sightline_campaign> -q -o ${out} --shard 3/2)
  sightline_bad_flag(campaign_threads_negative "--threads: -1 must be >= 0"
                     $<TARGET_FILE:sightline_campaign> -q -o ${out} -j -1)
  sightline_bad_flag(campaign_flights_fraction "--flights: 2.5 is not an integer"
                     $<TARGET_FILE:sightline_campaign> -q -o ${out} -n 2.5)
  sightline_bad_flag(soak_fault_rate_nan "--fault-rate: nan is not a finite number"
                     $<TARGET_FILE:sightline_soak> -o ${out} --fault-rate nan)
  sightline_bad_flag(soak_seed_negative "--seed: -5 must be >= 0" $<TARGET_FILE:sightline_soak> -o ${out} --seed -5)
  sightline_bad_flag(soak_scenario_missing "scenario: File does not exist"
                     $<TARGET_FILE:sightline_soak> -o ${out} -s ${out}/no_such_scenario.yaml)
  foreach(tool IN ITEMS sightline_fly sightline_campaign sightline_soak)
    add_test(NAME example.exit_codes_in_help.${tool}
             COMMAND ${CMAKE_COMMAND} -DEXIT=0 "-DREGEX=Exit codes: 0 ok; 1 a flight.*3 bad input"
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake -- $<TARGET_FILE:${tool}> --help)
    set_tests_properties(example.exit_codes_in_help.${tool} PROPERTIES LABELS "example")
  endforeach()
endif()
