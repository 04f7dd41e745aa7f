# libFuzzer targets (MARKERFILL_FUZZ=ON, clang): protocol decoders, the C3D/TRC/CSV and lab-export
# readers and the NatNet and Qualisys RT decoders. scripts/fuzz builds and runs them; CI runs each for a few seconds.
foreach(name protocol c3d trc csv lab_exports)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE markerfill::protocol markerfill::formats)
  markerfill_configure_target(fuzz_${name})
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()

foreach(name natnet qtm)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE markerfill::bridges)
  markerfill_configure_target(fuzz_${name})
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
