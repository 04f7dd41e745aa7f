# python/: the `markerfill` Python package. The build assembles it in
# ${CMAKE_BINARY_DIR}/python/markerfill (the .py sources, the wire decoder from clients/python
# and the _core extension), so PYTHONPATH=build/python imports it; `cmake --install` copies it
# to the interpreter's site-packages (or MARKERFILL_PYTHON_INSTALL_DIR).

if(MARKERFILL_SANITIZE)
  # An ASan-instrumented extension cannot be loaded into an uninstrumented python3.
  message(STATUS "python: not built with MARKERFILL_SANITIZE (use a separate build)")
  return()
endif()

markerfill_find_python3()  # cmake/MarkerfillTarget.cmake
if(NOT MARKERFILL_PYTHON3)
  message(STATUS "python: no python3 with numpy; the markerfill Python package is not built")
  return()
endif()

set(PYTHON_EXECUTABLE "${MARKERFILL_PYTHON3}" CACHE FILEPATH "" FORCE)
find_package(pybind11 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "python: pybind11 not found (Debian: pybind11-dev); the Python package is not built")
  return()
endif()
message(STATUS "python: building the markerfill package for ${MARKERFILL_PYTHON3}")

# The extension is a shared object: the static libraries it links need position-independent code.
set_target_properties(markerfill_engine markerfill_formats markerfill_protocol markerfill_app
                      PROPERTIES POSITION_INDEPENDENT_CODE ON)

set(MARKERFILL_PYTHON_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/markerfill)
# NO_EXTRAS: no LTO / stripping, which would compile the static libraries' objects again.
pybind11_add_module(markerfill_python_core MODULE NO_EXTRAS
                    src/module.cpp src/fill_adapter.cpp)
set_target_properties(markerfill_python_core PROPERTIES
  OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${MARKERFILL_PYTHON_PACKAGE_DIR}
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(markerfill_python_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_definitions(markerfill_python_core PRIVATE MARKERFILL_VERSION="${PROJECT_VERSION}")
target_link_libraries(markerfill_python_core PRIVATE markerfill::app markerfill::protocol)
markerfill_configure_target(markerfill_python_core)

# Pure-Python sources, copied at build time so edits show up after `cmake --build`. The wire
# decoder stays clients/python/markerfill_client.py (one decoder for the script and the package).
file(GLOB MARKERFILL_PYTHON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/markerfill/*.py
     ${CMAKE_CURRENT_SOURCE_DIR}/markerfill/*.pyi ${CMAKE_CURRENT_SOURCE_DIR}/markerfill/py.typed)
set(_markerfill_wire_source ${PROJECT_SOURCE_DIR}/clients/python/markerfill_client.py)
set(_copied)
foreach(source IN LISTS MARKERFILL_PYTHON_SOURCES)
  get_filename_component(name ${source} NAME)
  add_custom_command(OUTPUT ${MARKERFILL_PYTHON_PACKAGE_DIR}/${name}
                     COMMAND ${CMAKE_COMMAND} -E copy ${source} ${MARKERFILL_PYTHON_PACKAGE_DIR}/${name}
                     DEPENDS ${source} VERBATIM)
  list(APPEND _copied ${MARKERFILL_PYTHON_PACKAGE_DIR}/${name})
endforeach()
add_custom_command(OUTPUT ${MARKERFILL_PYTHON_PACKAGE_DIR}/wire.py
                   COMMAND ${CMAKE_COMMAND} -E copy ${_markerfill_wire_source}
                           ${MARKERFILL_PYTHON_PACKAGE_DIR}/wire.py
                   DEPENDS ${_markerfill_wire_source} VERBATIM)
list(APPEND _copied ${MARKERFILL_PYTHON_PACKAGE_DIR}/wire.py)
add_custom_target(markerfill_python ALL DEPENDS ${_copied} markerfill_python_core)

# Where `cmake --install` puts the package: the interpreter's site-packages under the prefix
# (Debian: /usr/local/lib/python3.11/dist-packages for the default prefix /usr/local).
if(NOT MARKERFILL_PYTHON_INSTALL_DIR)
  execute_process(COMMAND "${MARKERFILL_PYTHON3}" ${CMAKE_CURRENT_SOURCE_DIR}/site_dir.py
                          "${CMAKE_INSTALL_PREFIX}"
                  OUTPUT_VARIABLE _markerfill_site_dir OUTPUT_STRIP_TRAILING_WHITESPACE)
  set(MARKERFILL_PYTHON_INSTALL_DIR "${_markerfill_site_dir}" CACHE STRING
      "Where cmake --install puts the markerfill package (relative: under the prefix)")
endif()
install(DIRECTORY ${MARKERFILL_PYTHON_PACKAGE_DIR} DESTINATION ${MARKERFILL_PYTHON_INSTALL_DIR}
        PATTERN "__pycache__" EXCLUDE)
