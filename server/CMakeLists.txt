# server: markerfilld, owns sockets, signals and timers.
find_package(cppzmq REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

file(GLOB MARKERFILL_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(REMOVE_ITEM MARKERFILL_SERVER_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp)
add_library(markerfill_server STATIC ${MARKERFILL_SERVER_SOURCES})
add_library(markerfill::server ALIAS markerfill_server)
target_include_directories(markerfill_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(markerfill_server
  PUBLIC markerfill::engine markerfill::protocol markerfill::redis cppzmq nlohmann_json::nlohmann_json
         Threads::Threads
  PRIVATE markerfill::keys Boost::headers spdlog::spdlog CLI11::CLI11)
target_compile_definitions(markerfill_server PRIVATE MARKERFILL_VERSION="${PROJECT_VERSION}")
markerfill_configure_target(markerfill_server)

add_executable(markerfilld src/main.cpp)
target_link_libraries(markerfilld PRIVATE markerfill_server)
markerfill_configure_target(markerfilld)
install(TARGETS markerfilld RUNTIME DESTINATION bin)
