# Tests for engine/.
add_subdirectory(baselines)

foreach(name training_stats subspace_model kalman_filter rts_smoother fixed_lag_smoother
             offline_filler streaming_filler gap_refinement rigid_transform cubic_spline
             relational_predictor exemplar_predictor causal_exemplar gap_fusion subspace_predictor
             symmetric_eigen task_runner stream_refit gap_policy)
  markerfill_add_test(engine_${name}_test SOURCES ${name}_test.cpp LIBS markerfill::engine)
endforeach()
markerfill_add_test(engine_causal_relational_test SOURCES causal_relational_test.cpp LIBS markerfill::engine)
markerfill_add_test(engine_streaming_schedule_test SOURCES streaming_schedule_test.cpp LIBS markerfill::engine)
# Streaming accuracy targets on the bundled recordings (reads C3D through formats/).
markerfill_add_test(engine_streaming_accuracy_test SOURCES streaming_accuracy_test.cpp
                    LIBS markerfill::engine markerfill::formats)
# The calibration of the reported 1σ (synthetic Gaussian errors and a bundled recording).
markerfill_add_test(engine_sd_calibration_test SOURCES sd_calibration_test.cpp
                    LIBS markerfill::engine markerfill::formats)
# The published method as the fill of gaps without leave-out evidence (a bundled recording).
markerfill_add_test(engine_published_predictor_test SOURCES published_predictor_test.cpp
                    LIBS markerfill::engine markerfill::formats)
