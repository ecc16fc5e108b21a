# Tests for include/sightline/models/
sightline_add_test(test_quadrotor_model test_quadrotor_model.cpp)
