# test_embed.cmake — the example game in tests/embed builds against the
# INSTALLED package from a separate CMake project and its sky pixels match `cumulus render`.
#   cmake -DBUILD=<build dir> -DSRC=<source dir> -DCUMULUS=<cumulus exe> -DTMP=<dir> -P test_embed.cmake
# Steps: install the "cumulus" component into TMP/prefix; configure + build tests/embed with
# CMAKE_PREFIX_PATH=TMP/prefix; `cumulus render` the scene → ref.png; run the example with --ref.
set(scene "${SRC}/tests/embed/sky_scene.json")
set(eye "-3000,50,0")
set(look "0,1200,0")
set(size "241x161")
file(REMOVE_RECURSE "${TMP}")
file(MAKE_DIRECTORY "${TMP}")
function(run what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message(STATUS "${what}: rc=${rc}\n${out}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${what} failed (${rc}):\n${out}\n${err}")
  endif()
endfunction()
# The library and the executable must come from the same sources (a stale one would differ).
run("build library and cumulus" ${CMAKE_COMMAND} --build "${BUILD}" --target cumulus_lib cumulus)
run("install" ${CMAKE_COMMAND} --install "${BUILD}" --prefix "${TMP}/prefix" --component cumulus)
foreach(f include/cumulus/cumulus.h lib/libcumulus.a lib/cmake/cumulus/cumulusConfig.cmake lib/pkgconfig/cumulus.pc
          share/cumulus/assets/shaders/cloud.frag)
  if(NOT EXISTS "${TMP}/prefix/${f}")
    message(FATAL_ERROR "install is missing ${f}")
  endif()
endforeach()
run("configure example" ${CMAKE_COMMAND} -S "${SRC}/tests/embed" -B "${TMP}/build" "-DCMAKE_PREFIX_PATH=${TMP}/prefix"
    -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_C_FLAGS=${SAN}" "-DCMAKE_EXE_LINKER_FLAGS=${SAN}")
run("build example" ${CMAKE_COMMAND} --build "${TMP}/build")
run("cumulus render" ${CUMULUS} render "${scene}" --eye ${eye} --look ${look} --fov 60 --size ${size}
    --out "${TMP}/ref.png")
run("example" "${TMP}/build/embed_game" "${scene}" --eye ${eye} --look ${look} --fov 60 --size ${size}
    --ref "${TMP}/ref.png" --out "${TMP}/game.ppm")
# pkg-config alone: compile, link and run a headless program against the same prefix.
find_program(PKG_CONFIG_EXE pkg-config REQUIRED)
set(ENV{PKG_CONFIG_PATH} "${TMP}/prefix/lib/pkgconfig")
execute_process(COMMAND ${PKG_CONFIG_EXE} --cflags --libs --static cumulus RESULT_VARIABLE rc OUTPUT_VARIABLE flags
                OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "pkg-config cumulus failed")
endif()
separate_arguments(flags UNIX_COMMAND "${flags}")
separate_arguments(san UNIX_COMMAND "${SAN}")
run("pkg-config build" ${CC} ${san} "${SRC}/tests/embed/pc_check.c" -o "${TMP}/pc_check" ${flags})
run("pkg-config program" "${TMP}/pc_check")
