# Tests for app/: the fill request and use case, the memory cap, units, the evaluation harness,
# gap simulation and occlusion specs.
foreach(name fill gap_simulation evaluation_metrics evaluation occlusion)
  markerfill_add_test(app_${name}_test SOURCES ${name}_test.cpp LIBS markerfill::app)
endforeach()
