# Tests for include/sightline/sim/
