# protocol: wire message structs and codecs. No sockets; nlohmann_json and the standard library.
find_package(nlohmann_json 3 REQUIRED)

file(GLOB_RECURSE MARKERFILL_PROTOCOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(markerfill_protocol STATIC ${MARKERFILL_PROTOCOL_SOURCES})
add_library(markerfill::protocol ALIAS markerfill_protocol)
target_include_directories(markerfill_protocol PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Public: StatusMessage and ControlMessage carry nlohmann::json members.
target_link_libraries(markerfill_protocol PUBLIC markerfill::common nlohmann_json::nlohmann_json)
markerfill_configure_target(markerfill_protocol)
