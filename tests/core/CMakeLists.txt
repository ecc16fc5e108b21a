# Tests for include/sightline/core/
