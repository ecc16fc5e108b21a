# Tests for include/sightline/sim/
sightline_add_test(test_multirotor_plant test_multirotor_plant.cpp)
sightline_add_test(test_attitude_controller test_attitude_controller.cpp)
