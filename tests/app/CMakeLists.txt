# Tests for app/: the fill request and use case, the memory cap, units, the evaluation harness,
# gap simulation and occlusion specs.
foreach(name fill gap_simulation evaluation_metrics evaluation occlusion)
  markerfill_add_test(app_${name}_test SOURCES ${name}_test.cpp LIBS markerfill::app)
endforeach()
# Many trials: manifest, shards, the Slurm / Kubernetes environment, batches over tests/data.
find_package(nlohmann_json 3 REQUIRED)
markerfill_add_test(app_batch_test SOURCES batch_test.cpp LIBS markerfill::app
                    nlohmann_json::nlohmann_json)
