# bridges: decoders and mappings for capture-system protocols (NatNet). No sockets, so every
# decoder can be fuzzed and golden-tested on recorded packets.
file(GLOB MARKERFILL_BRIDGES_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(markerfill_bridges STATIC ${MARKERFILL_BRIDGES_SOURCES})
add_library(markerfill::bridges ALIAS markerfill_bridges)
target_include_directories(markerfill_bridges PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(markerfill_bridges PUBLIC markerfill::common markerfill::protocol)
markerfill_configure_target(markerfill_bridges)
