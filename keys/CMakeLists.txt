# keys/: CURVE key files (markerfill keygen, --curve-key), shared by markerfilld and the clients.
find_package(cppzmq REQUIRED)

add_library(markerfill_keys STATIC src/curve_keys.cpp)
add_library(markerfill::keys ALIAS markerfill_keys)
target_include_directories(markerfill_keys PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# cppzmq for libzmq's zmq_has / zmq_curve_keypair / zmq_curve_public.
target_link_libraries(markerfill_keys PUBLIC markerfill::common PRIVATE cppzmq)
markerfill_configure_target(markerfill_keys)
