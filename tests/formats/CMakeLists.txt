# Tests for formats/. One binary per source file of the library, plus the shared-data check.
foreach(name result trial text_fields file_io c3d_common c3d_reader c3d_writer trc csv trial_io
             trial_writer
             lab_exports shared_data)
  markerfill_add_test(formats_${name}_test SOURCES ${name}_test.cpp LIBS markerfill::formats)
  # White-box tests include the library's private headers.
  target_include_directories(formats_${name}_test PRIVATE ${CMAKE_SOURCE_DIR}/formats/src)
endforeach()
