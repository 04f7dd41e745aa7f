# Tests for engine/baselines.
