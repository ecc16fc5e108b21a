# Tests for include/sightline/solvers/
