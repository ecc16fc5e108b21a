# Tests for include/sightline/core/
sightline_add_test(test_validation test_validation.cpp)
sightline_add_test(test_trig test_trig.cpp)
