# Tests for include/sightline/costs/
