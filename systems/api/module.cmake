# api — the public embedding API (issue 12): engine/include/cumulus/cumulus.h, implemented by
# engine/api/api.c (+ gl_api.c and the scene→renderer glue app/gfx_scene.c with GL). Included after
# the engine and systems modules (CU_LATE_MODULES), so every cu_<module> target exists here.
#
# Outputs: the OBJECT library cu_api and one self-contained static library `cumulus`
# (libcumulus.a: the API plus the engine and system modules it needs), installed with the header,
# the shaders, a CMake package (find_package(cumulus) → cumulus::cumulus) and cumulus.pc.
set(CU_API_SOURCES engine/api/api.c)
if(CUMULUS_GL)
  list(APPEND CU_API_SOURCES engine/api/gl_api.c app/gfx_scene.c systems/billboard/cloud_gpu_gl.c)
endif()
add_library(cu_api OBJECT ${CU_API_SOURCES})
target_link_libraries(cu_api PUBLIC PkgConfig::CJSON m)
if(CUMULUS_GL)
  target_link_libraries(cu_api PUBLIC PkgConfig::EPOXY)
endif()

set(CU_API_MODULES core ecs scene jobs assets gfx platform
                   cloud_model cloud_light cloud_bake terrain cloud_blend billboard)
set(CU_API_OBJS $<TARGET_OBJECTS:cu_api>)
foreach(m ${CU_API_MODULES})
  if(TARGET cu_${m})
    list(APPEND CU_API_OBJS $<TARGET_OBJECTS:cu_${m}>)
  endif()
endforeach()
add_library(cumulus_lib STATIC ${CU_API_OBJS})
set_target_properties(cumulus_lib PROPERTIES OUTPUT_NAME cumulus)
target_include_directories(cumulus_lib INTERFACE $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/engine/include>)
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
install(FILES engine/include/cumulus/cumulus.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/cumulus COMPONENT cumulus)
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
                   -DTMP=${CMAKE_BINARY_DIR}/test-tmp/headers -P ${CMAKE_SOURCE_DIR}/engine/api/test_headers.cmake)
  set_tests_properties(test_headers PROPERTIES TIMEOUT 60)
endif()
if(CUMULUS_GL)
  cu_add_test(test_api_gl SOURCES tests/unit/test_api_gl.c LIBS cumulus_lib PkgConfig::EPOXY LABELS gfx TIMEOUT 180)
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
                   -P ${CMAKE_SOURCE_DIR}/engine/api/test_embed.cmake)
  set_tests_properties(test_embed PROPERTIES LABELS gfx TIMEOUT 300
                       ENVIRONMENT "LSAN_OPTIONS=suppressions=${CMAKE_SOURCE_DIR}/tests/lsan.supp")
endif()
