# redis: a small RAII wrapper of hiredis (libhiredis-dev) and the fleet's key names and
# checkpoint layout, shared by markerfilld's Redis worker and the CLI's redis:// endpoints.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HIREDIS REQUIRED IMPORTED_TARGET hiredis)

file(GLOB MARKERFILL_REDIS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(markerfill_redis STATIC ${MARKERFILL_REDIS_SOURCES})
add_library(markerfill::redis ALIAS markerfill_redis)
target_include_directories(markerfill_redis PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(markerfill_redis PUBLIC markerfill::common PRIVATE PkgConfig::HIREDIS)
markerfill_configure_target(markerfill_redis)
