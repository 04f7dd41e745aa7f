# clients: the markerfill command-line tool.
find_package(CLI11 REQUIRED)
find_package(cppzmq REQUIRED)
find_package(Boost 1.74 REQUIRED)
# liblo (liblo-dev) for `markerfill bridge osc`.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBLO REQUIRED IMPORTED_TARGET liblo)

file(GLOB MARKERFILL_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(REMOVE_ITEM MARKERFILL_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp)
add_library(markerfill_cli STATIC ${MARKERFILL_CLI_SOURCES})
target_include_directories(markerfill_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
# The use cases (fill, evaluate) are markerfill::app; the commands parse flags and print.
target_link_libraries(markerfill_cli PUBLIC markerfill::app markerfill::engine markerfill::formats
                                            markerfill::protocol markerfill::redis markerfill::keys
                                            markerfill::bridges
                                            PkgConfig::LIBLO CLI11::CLI11 cppzmq
                                            Boost::headers Threads::Threads)
# `markerfill view` serves the page and three.js from here unless --web-root says otherwise.
target_compile_definitions(markerfill_cli PRIVATE
                           MARKERFILL_WEB_ROOT="${CMAKE_CURRENT_SOURCE_DIR}/web")
markerfill_configure_target(markerfill_cli)

add_executable(markerfill src/main.cpp)
target_link_libraries(markerfill PRIVATE markerfill_cli)
markerfill_configure_target(markerfill)
