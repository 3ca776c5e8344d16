# api — the public embedding API (docs/embedding.md): systems/api/include/cumulus/cumulus.h, implemented by
# systems/api/api.c (+ gl_api.c with GL). The top of systems/: it composes the cloud run time (and,
# with GL, the frame and the billboards' GL half); nothing in systems/ links it.
#
# Outputs: the module cu_api and one self-contained static library `cumulus` (libcumulus.a: the
# objects of the API and of every module it links, directly or not), installed with the header,
# the shaders, a CMake package (find_package(cumulus) → cumulus::cumulus) and cumulus.pc.
set(CU_API_SOURCES systems/api/api.c systems/api/sun_api.c)
if(CUMULUS_GL)
  list(APPEND CU_API_SOURCES systems/api/gl_api.c)
endif()
add_library(cu_api STATIC ${CU_API_SOURCES})
cu_module_include(cu_api systems/api)
target_include_directories(cu_api PUBLIC ${CMAKE_SOURCE_DIR}/systems/api/include)
target_link_libraries(cu_api PRIVATE cu_billboard cu_cloud_bake cu_assets cu_jobs cu_ecs cu_scene cu_solar cu_core
                      PkgConfig::CJSON m)
if(CUMULUS_GL)
  target_link_libraries(cu_api PRIVATE cu_billboard_gl cu_frame cu_gfx PkgConfig::EPOXY)
endif()

cu_link_closure(cu_api CU_API_MODULES)
set(CU_API_OBJS)
foreach(t ${CU_API_MODULES})
  get_target_property(type ${t} TYPE)
  if(NOT type STREQUAL "INTERFACE_LIBRARY")
    list(APPEND CU_API_OBJS $<TARGET_OBJECTS:${t}>)
  endif()
endforeach()
add_library(cumulus_lib STATIC ${CU_API_OBJS})
set_target_properties(cumulus_lib PROPERTIES OUTPUT_NAME cumulus)
target_include_directories(cumulus_lib INTERFACE $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/systems/api/include>)
target_link_libraries(cumulus_lib PUBLIC PkgConfig::CJSON PkgConfig::STB Threads::Threads m)
if(CUMULUS_GL)
  target_link_libraries(cumulus_lib PUBLIC PkgConfig::GLFW PkgConfig::EPOXY PkgConfig::EGL)
endif()

# ---- install: header, library, shaders, CMake package, pkg-config ----
include(GNUInstallDirs)
set(CU_PKG_REQUIRES "libcjson stb")
set(CU_PKG_GL OFF)
if(CUMULUS_GL)
  set(CU_PKG_REQUIRES "libcjson stb glfw3 epoxy egl")
  set(CU_PKG_GL ON)
endif()
install(FILES systems/api/include/cumulus/cumulus.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/cumulus COMPONENT cumulus)
install(TARGETS cumulus_lib ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT cumulus)
install(DIRECTORY assets/shaders DESTINATION ${CMAKE_INSTALL_DATADIR}/cumulus/assets COMPONENT cumulus)
configure_file(${CMAKE_SOURCE_DIR}/cmake/cumulusConfig.cmake.in ${CMAKE_BINARY_DIR}/cumulusConfig.cmake @ONLY)
configure_file(${CMAKE_SOURCE_DIR}/cmake/cumulus.pc.in ${CMAKE_BINARY_DIR}/cumulus.pc @ONLY)
include(CMakePackageConfigHelpers)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/cumulusConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_BINARY_DIR}/cumulusConfig.cmake ${CMAKE_BINARY_DIR}/cumulusConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cumulus COMPONENT cumulus)
install(FILES ${CMAKE_BINARY_DIR}/cumulus.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT cumulus)

# ---- tests ----
cu_add_test(test_api SOURCES tests/unit/test_api.c LIBS cumulus_lib TIMEOUT 180)
if(CUMULUS_TESTS)
  find_program(CU_CXX_COMPILER NAMES c++ g++ clang++)
  add_test(NAME test_headers
           COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DCC=${CMAKE_C_COMPILER} -DCXX=${CU_CXX_COMPILER}
                   -DTMP=${CMAKE_BINARY_DIR}/test-tmp/headers -P ${CMAKE_SOURCE_DIR}/systems/api/test_headers.cmake)
  set_tests_properties(test_headers PROPERTIES TIMEOUT 60)
endif()
if(CUMULUS_GL)
  cu_add_test(test_api_gl SOURCES tests/unit/test_api_gl.c LIBS cumulus_lib PkgConfig::EPOXY LABELS gfx TIMEOUT 180)
  if(CUMULUS_TESTS)
    # its own GL context (engine/platform's header; the code is in libcumulus)
    target_include_directories(test_api_gl PRIVATE $<TARGET_PROPERTY:cu_platform,INTERFACE_INCLUDE_DIRECTORIES>
                               $<TARGET_PROPERTY:cu_gfx,INTERFACE_INCLUDE_DIRECTORIES>) # the far-cloud cache off
  endif()
endif()
if(CUMULUS_TESTS AND CUMULUS_GL)
  # The example game against the installed package (needs the library and the executable built).
  # A sanitizer build installs an instrumented libcumulus.a: the example must be built the same way.
  set(CU_EMBED_SAN "")
  if(CUMULUS_SANITIZE)
    set(CU_EMBED_SAN "-fsanitize=address,undefined")
  elseif(CUMULUS_TSAN)
    set(CU_EMBED_SAN "-fsanitize=thread")
  endif()
  add_test(NAME test_embed
           COMMAND ${CMAKE_COMMAND} -DBUILD=${CMAKE_BINARY_DIR} -DSRC=${CMAKE_SOURCE_DIR} -DCUMULUS=$<TARGET_FILE:cumulus>
                   -DCC=${CMAKE_C_COMPILER} "-DSAN=${CU_EMBED_SAN}" -DTMP=${CMAKE_BINARY_DIR}/test-tmp/embed
                   -P ${CMAKE_SOURCE_DIR}/systems/api/test_embed.cmake)
  set_tests_properties(test_embed PROPERTIES LABELS gfx TIMEOUT 300
                       ENVIRONMENT "LSAN_OPTIONS=suppressions=${CMAKE_SOURCE_DIR}/tests/lsan.supp")
endif()
