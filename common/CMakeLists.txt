# common/: vocabulary types every layer shares (header-only, standard library only).
add_library(markerfill_common INTERFACE)
add_library(markerfill::common ALIAS markerfill_common)
target_include_directories(markerfill_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
