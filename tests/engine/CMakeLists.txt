# Tests for engine/.
add_subdirectory(baselines)
