# Shared compile settings for every target we own (not for third-party code).
function(markerfill_configure_target target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align
    -Woverloaded-virtual -Wimplicit-fallthrough)
  if(MARKERFILL_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(MARKERFILL_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer
                                             -fno-sanitize-recover=undefined)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()

# Sanitized test binaries must also link the runtime when they only consume our libraries.
function(markerfill_configure_executable target)
  markerfill_configure_target(${target})
endfunction()
