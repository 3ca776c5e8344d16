# cumulus — real-time cumulus clouds over a terrain (Heinzleiter et al., WSCG 2002, and beyond).
#
# Layout: every module is one folder with a `module.cmake` that declares one target (a static
# library, cu_<folder>) with its explicit source list, the modules it uses (target_link_libraries,
# PUBLIC when its headers expose them) and its tests. The layers, bottom to top: engine/ (core,
# ecs, jobs, assets, gfx, platform) → systems/ (the scene schema and every feature module) → the
# public API (systems/api) → editor/ → app/. A module sees the headers of the modules it links
# and of no other (cu_module_include below); tests/layering.cmake checks the layer order.
cmake_minimum_required(VERSION 3.20)
project(cumulus VERSION 0.1.0 LANGUAGES C)

option(CUMULUS_GL "Build the OpenGL renderer (GLFW window, EGL headless)" ON)
option(CUMULUS_EDITOR "Build the editor (needs CUMULUS_GL)" ON)
option(CUMULUS_TESTS "Build the tests" ON)
option(CUMULUS_STRICT "Treat warnings as errors, add -Wconversion -Wshadow" OFF)
option(CUMULUS_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(CUMULUS_TSAN "Build with -fsanitize=thread" OFF)
option(CUMULUS_HEAVY_TESTS "Add the long accuracy checks (minutes each; not in make test)" OFF)

if(NOT CUMULUS_GL)
  set(CUMULUS_EDITOR OFF)
endif()

# compile_commands.json: for tools, and for test_layering (every source compiled once).
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O2 -g")

add_compile_options(-Wall -Wextra -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE)
if(CUMULUS_STRICT)
  add_compile_options(-Werror -Wconversion -Wshadow)
endif()
if(CUMULUS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  add_compile_definitions(CUMULUS_SANITIZED=1)
endif()
if(CUMULUS_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
  add_compile_definitions(CUMULUS_SANITIZED=1)
endif()

find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
pkg_check_modules(CJSON REQUIRED IMPORTED_TARGET libcjson)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
if(CUMULUS_GL)
  pkg_check_modules(GLFW REQUIRED IMPORTED_TARGET glfw3>=3.3)
  pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
  pkg_check_modules(EGL REQUIRED IMPORTED_TARGET egl)
  add_compile_definitions(CUMULUS_HAVE_GL=1)
endif()
if(CUMULUS_EDITOR)
  add_compile_definitions(CUMULUS_HAVE_EDITOR=1)
endif()

add_compile_definitions(CUMULUS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# cu_module_include(TARGET DIR): `#include "NAME/x.h"` (NAME = DIR's last component) for TARGET and
# for every target that links it, and for no other. There is no project-wide include path: the
# folder ${CMAKE_BINARY_DIR}/inc/NAME holds one link, NAME → DIR, and is TARGET's public include
# directory, so a file that includes a header of a module its target does not link fails to compile.
function(cu_module_include target dir)
  get_filename_component(name ${dir} NAME)
  set(inc ${CMAKE_BINARY_DIR}/inc/${name})
  set(link ${inc}/${name})
  set(have "")
  if(IS_SYMLINK ${link})
    file(READ_SYMLINK ${link} have)
  endif()
  if(NOT have STREQUAL "${CMAKE_SOURCE_DIR}/${dir}")
    file(REMOVE ${link})
    file(MAKE_DIRECTORY ${inc})
    file(CREATE_LINK ${CMAKE_SOURCE_DIR}/${dir} ${link} SYMBOLIC)
  endif()
  get_target_property(type ${target} TYPE)
  if(type STREQUAL "INTERFACE_LIBRARY")
    target_include_directories(${target} INTERFACE ${inc})
  else()
    target_include_directories(${target} PUBLIC ${inc})
  endif()
endfunction()

# cu_link_closure(TARGET OUT): the cu_* library targets TARGET links, directly or through others
# (TARGET itself first), for the archives that gather a layer's objects.
function(cu_link_closure target out)
  set(seen ${target})
  set(queue ${target})
  while(queue)
    list(POP_FRONT queue t)
    get_target_property(libs ${t} LINK_LIBRARIES)
    get_target_property(ilibs ${t} INTERFACE_LINK_LIBRARIES)
    foreach(l ${libs} ${ilibs})
      string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" l "${l}")
      if(l MATCHES "^cu_" AND TARGET ${l} AND NOT l IN_LIST seen)
        list(APPEND seen ${l})
        list(APPEND queue ${l})
      endif()
    endforeach()
  endwhile()
  set(${out} ${seen} PARENT_SCOPE)
endfunction()

# The tests' own headers ("tests/test.h", "tests/fuzz/...", "tests/crash/...") and, built once,
# the harness every test executable links (tests/test_main.c: main, the case table, CHECK*).
add_library(cu_test_support INTERFACE)
cu_module_include(cu_test_support tests)
if(CUMULUS_TESTS)
  add_library(cu_test_main STATIC tests/test_main.c)
  target_link_libraries(cu_test_main PUBLIC cu_test_support cu_core m Threads::Threads)
endif()

if(CUMULUS_TESTS)
  enable_testing()
endif()

# cu_add_test(NAME SOURCES src... LIBS lib... [LABELS l...] [TIMEOUT s] [ARGS filter])
# A test executable exits CU_TEST_SKIP_STATUS when every case it ran skipped (tests/test.h):
# ctest reports that entry as skipped. add_test() entries that run a test executable directly
# declare the same SKIP_RETURN_CODE.
set(CU_TEST_SKIP_STATUS 77)
function(cu_add_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS;LABELS;ARGS" ${ARGN})
  if(NOT CUMULUS_TESTS)
    return()
  endif()
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} cu_test_main)
  add_test(NAME ${name} COMMAND ${name} ${T_ARGS} WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set_tests_properties(${name} PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${T_LABELS}")
  set_tests_properties(${name} PROPERTIES SKIP_RETURN_CODE ${CU_TEST_SKIP_STATUS})
endfunction()

# The modules, layer by layer (a module's folder is engine/NAME or systems/NAME, its target cu_NAME).
set(CU_ENGINE_MODULES core ecs doc jobs assets gfx platform)
set(CU_SYSTEM_MODULES solar scene cloud_model cloud_light cloud_bake reference terrain cloud_blend plan billboard
    playthrough report frame billboard_gl playthrough_gl)
foreach(m ${CU_ENGINE_MODULES})
  include(${CMAKE_SOURCE_DIR}/engine/${m}/module.cmake)
endforeach()
foreach(m ${CU_SYSTEM_MODULES})
  include(${CMAKE_SOURCE_DIR}/systems/${m}/module.cmake)
endforeach()
# The public embedding API (cumulus.h, libcumulus): the top of systems/, linked by nothing there.
include(${CMAKE_SOURCE_DIR}/systems/api/module.cmake)

# The two archives of the layers (every engine module; every system module), from the modules'
# objects: each source is still compiled once.
# cu_layer_archive(NAME MODULES...): the archive NAME of those modules' objects, with their include folders.
function(cu_layer_archive name)
  set(objs)
  set(incs)
  foreach(m ${ARGN})
    if(TARGET cu_${m})
      get_target_property(type cu_${m} TYPE)
      if(NOT type STREQUAL "INTERFACE_LIBRARY")
        list(APPEND objs $<TARGET_OBJECTS:cu_${m}>)
      endif()
      list(APPEND incs ${CMAKE_BINARY_DIR}/inc/${m})
    endif()
  endforeach()
  add_library(${name} STATIC ${objs})
  target_include_directories(${name} INTERFACE ${incs})
endfunction()
cu_layer_archive(cumulus_engine ${CU_ENGINE_MODULES})
target_link_libraries(cumulus_engine PUBLIC PkgConfig::CJSON PkgConfig::STB Threads::Threads m)
if(CUMULUS_GL)
  target_link_libraries(cumulus_engine PUBLIC PkgConfig::GLFW PkgConfig::EPOXY PkgConfig::EGL)
endif()

cu_layer_archive(cumulus_systems ${CU_SYSTEM_MODULES})
target_link_libraries(cumulus_systems PUBLIC cumulus_engine)

# The editor's GL-free core is always built (the fuzz and path tests read its input scripts); its
# window half and the `edit` command only with CUMULUS_EDITOR.
include(${CMAKE_SOURCE_DIR}/editor/module.cmake)
include(${CMAKE_SOURCE_DIR}/app/module.cmake)
if(CUMULUS_TESTS)
  include(${CMAKE_SOURCE_DIR}/tests/tests.cmake)
endif()

# Fuzz targets (libFuzzer; configure with CC=clang -DCUMULUS_FUZZ=ON).
include(${CMAKE_SOURCE_DIR}/tests/fuzz/fuzz.cmake OPTIONAL)

# Tests that open a GL context (EGL/llvmpipe, GLX under Xvfb) run with LeakSanitizer off: Mesa's
# driver sometimes leaves an allocation that LSan can only attribute to an unloaded module, which no
# suppression can match (tests/lsan.supp covers the rest). ASan and UBSan stay on for them; every
# other test keeps leak detection.
if(CUMULUS_TESTS AND CUMULUS_SANITIZE)
  get_property(_cu_all_tests DIRECTORY PROPERTY TESTS)
  foreach(_t ${_cu_all_tests})
    if(_t MATCHES "^(test_gfx|test_runtime_gpu|test_runtime_cli|test_api_gl|test_embed|play_|test_play_cli|test_editor_x|test_editor_gui|test_demo)")
      set_property(TEST ${_t} APPEND PROPERTY ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
    endif()
  endforeach()
endif()
