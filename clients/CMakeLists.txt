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
target_compile_definitions(markerfill PRIVATE MARKERFILL_VERSION="${PROJECT_VERSION}")
markerfill_configure_target(markerfill)

# `cmake --install`: the tool, and the viewer's page with the three.js module trees it loads
# (scripts/install-deps puts them in clients/web/node_modules) under share/markerfill/web, where
# an installed markerfill looks for them (../share/markerfill/web next to its bin/).
include(GNUInstallDirs)
install(TARGETS markerfill RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
set(_markerfill_web_dest ${CMAKE_INSTALL_DATADIR}/markerfill/web)
install(FILES web/index.html web/viewer.js web/sticks.js web/style.css DESTINATION ${_markerfill_web_dest})
set(_markerfill_three ${CMAKE_CURRENT_SOURCE_DIR}/web/node_modules/three)
if(EXISTS ${_markerfill_three}/build/three.module.js)
  install(DIRECTORY ${_markerfill_three}/build DESTINATION ${_markerfill_web_dest}/node_modules/three
          PATTERN "*.cjs" EXCLUDE)
  install(DIRECTORY ${_markerfill_three}/examples/jsm
          DESTINATION ${_markerfill_web_dest}/node_modules/three/examples)
  install(FILES ${_markerfill_three}/LICENSE ${_markerfill_three}/package.json
          DESTINATION ${_markerfill_web_dest}/node_modules/three)
else()
  message(STATUS "clients: no three.js in clients/web/node_modules (scripts/install-deps); "
                 "`cmake --install` installs the viewer page without it")
endif()
