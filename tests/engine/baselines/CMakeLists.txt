# Tests for engine/baselines.
markerfill_add_test(markerfill_engine_baselines_tests
  SOURCES
    linear_test.cpp
    msvd_test.cpp
    cv_kalman_test.cpp
  LIBS markerfill::engine)
