# Tests for include/sightline/costs/
sightline_add_test(test_cost_terms test_cost_terms.cpp)
