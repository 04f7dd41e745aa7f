# app/: the use cases both front ends share (fill a trial, evaluate methods), between
# engine/formats and the CLI / Python package. No sockets, no printing.
find_package(nlohmann_json 3 REQUIRED)

file(GLOB MARKERFILL_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(markerfill_app STATIC ${MARKERFILL_APP_SOURCES})
add_library(markerfill::app ALIAS markerfill_app)
target_include_directories(markerfill_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(markerfill_app PUBLIC markerfill::engine markerfill::formats
                                            Threads::Threads
                                     PRIVATE nlohmann_json::nlohmann_json)
markerfill_configure_target(markerfill_app)
