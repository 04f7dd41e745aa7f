# Manual pages (section 1) of markerfilld, markerfill and each of its commands, made by Debian's
# help2man from their --help and --version output, so a page never disagrees with the program.
# Installed under share/man/man1 (`man markerfill-fill` after `cmake --install`). Skipped, with
# a note, when help2man is not installed (scripts/install-deps installs it).
find_program(MARKERFILL_HELP2MAN help2man)
if(NOT MARKERFILL_HELP2MAN)
  message(STATUS "help2man not found: no manual pages (apt-get install help2man)")
  return()
endif()
include(GNUInstallDirs)
set(_man_dir ${CMAKE_BINARY_DIR}/man)
file(MAKE_DIRECTORY ${_man_dir})
set(_man_pages)

# page: file name without .1; target: the program; name: the NAME line; ARGN: the command words
# before --help.
function(markerfill_man_page page target name)
  set(_include ${_man_dir}/${page}.h2m)
  file(WRITE ${_include} "[NAME]\n${page} \\- ${name}\n")
  set(_help_option "--help")
  if(ARGN)
    list(JOIN ARGN " " _words)
    set(_help_option "${_words} --help")
  endif()
  add_custom_command(
    OUTPUT ${_man_dir}/${page}.1
    # (a sanitizer build's programs print their help as well; a leak report would not be help)
    COMMAND ${CMAKE_COMMAND} -E env ASAN_OPTIONS=detect_leaks=0
            ${MARKERFILL_HELP2MAN} --no-info --no-discard-stderr --section=1
            --include=${_include} --help-option=${_help_option} --version-option=--version
            --output=${_man_dir}/${page}.1 $<TARGET_FILE:${target}>
    DEPENDS ${target} ${_include}
    COMMENT "Manual page ${page}.1"
    VERBATIM)
  set(_man_pages ${_man_pages} ${_man_dir}/${page}.1 PARENT_SCOPE)
endfunction()

markerfill_man_page(markerfilld markerfilld
                    "receive live marker frames over ZeroMQ or Redis, fill their gaps, publish them")
markerfill_man_page(markerfill markerfill "fill gaps in optical motion-capture marker data")
markerfill_man_page(markerfill-fill markerfill "fill the gaps of a recording or of many" fill)
markerfill_man_page(markerfill-info markerfill "frames, markers, rate, units and gaps of a recording"
                    info)
markerfill_man_page(markerfill-evaluate markerfill
                    "accuracy of the gap fill against baselines on simulated gaps" evaluate)
markerfill_man_page(markerfill-replay markerfill "stream a recording to markerfilld" replay)
markerfill_man_page(markerfill-record markerfill "record a stream published by markerfilld" record)
markerfill_man_page(markerfill-tail markerfill "print what markerfilld publishes" tail)
markerfill_man_page(markerfill-keygen markerfill "write a CURVE key pair" keygen)
markerfill_man_page(markerfill-status markerfill "print a markerfilld fleet on Redis" status)
markerfill_man_page(markerfill-view markerfill "show a live stream or a file in 3D in the browser"
                    view)
markerfill_man_page(markerfill-bridge-natnet markerfill
                    "OptiTrack Motive (NatNet) frames into markerfilld" bridge natnet)
markerfill_man_page(markerfill-bridge-qtm markerfill
                    "Qualisys QTM (RT protocol) frames into markerfilld" bridge qtm)
markerfill_man_page(markerfill-bridge-osc markerfill "markerfilld's filled frames out as OSC"
                    bridge osc)
markerfill_man_page(markerfill-serve-qtm markerfill
                    "serve markerfilld's filled stream to Qualisys RT clients" serve qtm)

add_custom_target(markerfill_man_pages ALL DEPENDS ${_man_pages})
install(FILES ${_man_pages} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
