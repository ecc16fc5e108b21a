# Tests for include/sightline/models/
