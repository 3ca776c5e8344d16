# cumulus — real-time cumulus clouds over a terrain (Heinzleiter et al., WSCG 2002, and beyond).
#
# Layout: every module lives in its own folder with a `module.cmake` that declares one OBJECT
# library (explicit source list) and its tests. The two static libraries the design card asks for,
# cumulus_engine and cumulus_systems, are assembled from those objects here, so a module can be
# built and tested on its own while it is being written.
cmake_minimum_required(VERSION 3.20)
project(cumulus VERSION 0.1.0 LANGUAGES C)

option(CUMULUS_GL "Build the OpenGL renderer (GLFW window, EGL headless)" ON)
option(CUMULUS_EDITOR "Build the editor (needs CUMULUS_GL)" ON)
option(CUMULUS_TESTS "Build the tests" ON)
option(CUMULUS_STRICT "Treat warnings as errors, add -Wconversion -Wshadow" OFF)
option(CUMULUS_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(CUMULUS_TSAN "Build with -fsanitize=thread" OFF)

if(NOT CUMULUS_GL)
  set(CUMULUS_EDITOR OFF)
endif()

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

include_directories(${CMAKE_SOURCE_DIR}/engine/include ${CMAKE_SOURCE_DIR}/engine ${CMAKE_SOURCE_DIR}/systems ${CMAKE_SOURCE_DIR})
add_compile_definitions(CUMULUS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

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
  add_executable(${name} ${T_SOURCES} ${CMAKE_SOURCE_DIR}/tests/test_main.c)
  target_link_libraries(${name} PRIVATE ${T_LIBS} cu_core m Threads::Threads)
  add_test(NAME ${name} COMMAND ${name} ${T_ARGS} WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set_tests_properties(${name} PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${T_LABELS}")
  set_tests_properties(${name} PROPERTIES SKIP_RETURN_CODE ${CU_TEST_SKIP_STATUS})
endfunction()

# Engine modules (the core first: everything links it).
set(CU_ENGINE_MODULES core ecs doc scene jobs assets gfx platform)
set(CU_LATE_MODULES api)
set(CU_SYSTEM_MODULES cloud_model cloud_light cloud_bake reference terrain cloud_blend billboard playthrough report plan)
foreach(m ${CU_ENGINE_MODULES})
  include(${CMAKE_SOURCE_DIR}/engine/${m}/module.cmake OPTIONAL)
endforeach()
foreach(m ${CU_SYSTEM_MODULES})
  include(${CMAKE_SOURCE_DIR}/systems/${m}/module.cmake OPTIONAL)
endforeach()
# Modules that build on both engine and systems (the public embedding API) come last.
foreach(m ${CU_LATE_MODULES})
  include(${CMAKE_SOURCE_DIR}/engine/${m}/module.cmake OPTIONAL)
endforeach()

set(CU_ENGINE_OBJS)
foreach(m ${CU_ENGINE_MODULES})
  if(TARGET cu_${m})
    list(APPEND CU_ENGINE_OBJS $<TARGET_OBJECTS:cu_${m}>)
  endif()
endforeach()
add_library(cumulus_engine STATIC ${CU_ENGINE_OBJS})
target_link_libraries(cumulus_engine PUBLIC PkgConfig::CJSON PkgConfig::STB Threads::Threads m)
if(CUMULUS_GL)
  target_link_libraries(cumulus_engine PUBLIC PkgConfig::GLFW PkgConfig::EPOXY PkgConfig::EGL)
endif()

set(CU_SYSTEM_OBJS)
foreach(m ${CU_SYSTEM_MODULES})
  if(TARGET cu_${m})
    list(APPEND CU_SYSTEM_OBJS $<TARGET_OBJECTS:cu_${m}>)
  endif()
endforeach()
add_library(cumulus_systems STATIC ${CU_SYSTEM_OBJS})
target_link_libraries(cumulus_systems PUBLIC cumulus_engine)

if(CUMULUS_EDITOR)
  include(${CMAKE_SOURCE_DIR}/editor/module.cmake OPTIONAL)
endif()
include(${CMAKE_SOURCE_DIR}/app/module.cmake)
if(CUMULUS_TESTS)
  include(${CMAKE_SOURCE_DIR}/tests/tests.cmake OPTIONAL)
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
