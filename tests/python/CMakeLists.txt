# The markerfill Python package's pytest suite (tests/python/*.py), against the package the
# build assembled in <build>/python and the real markerfill / markerfilld binaries.
if(NOT TARGET markerfill_python_core)
  message(STATUS "tests/python: the Python package is not built; its tests are not added")
  return()
endif()
if(TARGET markerfilld)
  set(_python_daemon $<TARGET_FILE:markerfilld>)
else()
  set(_python_daemon "")
endif()
# -p no:cacheprovider: no .pytest_cache in the source tree. pytest exits 5 when it collects no
# test, which ctest counts as a failure like any non-zero code; conftest.py also fails the run
# when fewer tests pass than MARKERFILL_PYTEST_MIN_PASSED.
add_test(NAME python_package
         COMMAND ${MARKERFILL_PYTHON3} -B -m pytest -q -rs -p no:cacheprovider
                 ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(python_package PROPERTIES
  ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;MARKERFILL_CLI=$<TARGET_FILE:markerfill>;MARKERFILL_DAEMON=${_python_daemon};MARKERFILL_TEST_DATA_DIR=${MARKERFILL_TEST_DATA_DIR};MARKERFILL_PYTEST_MIN_PASSED=65"
  TIMEOUT 900)

# `cmake --install --prefix`: the installed programs, viewer page and package work outside the
# build tree.
add_test(NAME python_install
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh ${CMAKE_BINARY_DIR}
                 ${MARKERFILL_PYTHON3} ${MARKERFILL_PYTHON_INSTALL_DIR}
                 ${MARKERFILL_TEST_DATA_DIR}/c3dorg-sample01_Eb015pr.c3d
                 ${CMAKE_CURRENT_BINARY_DIR}/install_stage ${PROJECT_VERSION})
set_tests_properties(python_install PROPERTIES TIMEOUT 300)

# `pip install ./python` into a venv, offline. Its CMake build folder is the one setup.py uses by
# default, <source>/build-pip, kept between runs: beside build/, so ccache (base dir: the
# source's parent, scripts/build) serves the objects the main build compiled.
add_test(NAME python_pip_install
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/pip_install_test.sh ${PROJECT_SOURCE_DIR}
                 ${MARKERFILL_PYTHON3} ${MARKERFILL_TEST_DATA_DIR}/c3dorg-sample01_Eb015pr.c3d
                 ${CMAKE_CURRENT_BINARY_DIR}/pip_stage ${PROJECT_SOURCE_DIR}/build-pip
                 ${PROJECT_VERSION})
set_tests_properties(python_pip_install PROPERTIES TIMEOUT 1200)
