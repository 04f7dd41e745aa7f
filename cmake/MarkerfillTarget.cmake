# Shared compile settings for every target we own (not for third-party code).
#
# Build variants (each its own build directory; see .ci/run):
#   MARKERFILL_SANITIZE    AddressSanitizer + UndefinedBehaviorSanitizer
#   MARKERFILL_TSAN        ThreadSanitizer (CI builds only the server and streaming tests)
#   MARKERFILL_ASSERTIONS  assert() and libstdc++ assertions on in our code even in Release
#                          (-UNDEBUG -D_GLIBCXX_ASSERTIONS, the INTERFACE target
#                          markerfill_assertions; third-party code is untouched)
#   MARKERFILL_FUZZ        libFuzzer targets in tests/fuzz (clang; ASan + UBSan)
option(MARKERFILL_TSAN "Build with ThreadSanitizer" OFF)
option(MARKERFILL_ASSERTIONS "assert() and _GLIBCXX_ASSERTIONS on in our targets" OFF)
option(MARKERFILL_FUZZ "Build the libFuzzer targets (clang)" OFF)

if(MARKERFILL_SANITIZE AND MARKERFILL_TSAN)
  message(FATAL_ERROR "MARKERFILL_SANITIZE and MARKERFILL_TSAN exclude each other")
endif()

add_library(markerfill_assertions INTERFACE)
target_compile_options(markerfill_assertions INTERFACE -UNDEBUG -D_GLIBCXX_ASSERTIONS)

function(markerfill_configure_target target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align
    -Woverloaded-virtual -Wimplicit-fallthrough)
  if(MARKERFILL_NATIVE AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU"
     AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    # GCC 12's AVX intrinsics leave their undefined vectors self-initialised (__m256d __Y = __Y),
    # which -Wmaybe-uninitialized reports wherever Eigen inlines them into our code (GCC bug
    # 105593, fixed in GCC 13).
    target_compile_options(${target} PRIVATE -Wno-maybe-uninitialized)
  endif()
  if(MARKERFILL_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  # Fuzzing instruments only the code under test (decoders, readers) and the targets.
  set(_fuzzed OFF)
  if(MARKERFILL_FUZZ AND target MATCHES "^(markerfill_protocol|markerfill_formats|fuzz_.*)$")
    set(_fuzzed ON)
  endif()
  if(MARKERFILL_SANITIZE OR _fuzzed)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer
                                             -fno-sanitize-recover=undefined)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
  if(_fuzzed)
    # Coverage instrumentation for libFuzzer.
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
  if(MARKERFILL_TSAN)
    target_compile_options(${target} PRIVATE -fsanitize=thread -fno-omit-frame-pointer)
    target_link_options(${target} PRIVATE -fsanitize=thread)
  endif()
  if(MARKERFILL_ASSERTIONS)
    target_link_libraries(${target} PRIVATE markerfill_assertions)
  endif()
endfunction()

# Sanitized test binaries must also link the runtime when they only consume our libraries.
function(markerfill_configure_executable target)
  markerfill_configure_target(${target})
endfunction()

# Sets the cache variable MARKERFILL_PYTHON3 to a Python 3 that can import numpy: the one on PATH
# when it has numpy, else /usr/bin/python3 (Debian's python3-numpy lives there even when a pyenv
# shadows it); empty when neither has it. Used by the Python package and the Python client test.
function(markerfill_find_python3)
  set(MARKERFILL_PYTHON3 "" CACHE FILEPATH "Python 3 with numpy, for the Python package and tests")
  if(MARKERFILL_PYTHON3)
    return()
  endif()
  find_program(_markerfill_path_python3 NAMES python3)
  foreach(candidate IN ITEMS "${_markerfill_path_python3}" /usr/bin/python3)
    if(candidate AND EXISTS "${candidate}")
      execute_process(COMMAND "${candidate}" -c "import numpy"
                      RESULT_VARIABLE _markerfill_numpy_rc OUTPUT_QUIET ERROR_QUIET)
      if(_markerfill_numpy_rc EQUAL 0)
        set(MARKERFILL_PYTHON3 "${candidate}" CACHE FILEPATH
            "Python 3 with numpy, for the Python package and tests" FORCE)
        return()
      endif()
    endif()
  endforeach()
endfunction()
