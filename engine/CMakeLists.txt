# engine: pure numerics. Eigen only (and std::thread): no I/O, sockets, JSON or clocks.
file(GLOB_RECURSE MARKERFILL_ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(markerfill_engine STATIC ${MARKERFILL_ENGINE_SOURCES})
add_library(markerfill::engine ALIAS markerfill_engine)
target_include_directories(markerfill_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(markerfill_engine PUBLIC Eigen3::Eigen Threads::Threads)
markerfill_configure_target(markerfill_engine)
