# test_headers.cmake — every public header (systems/api/include/cumulus/*.h) compiles alone as C99, C11
# and C++11 with -pedantic -Wall -Wextra -Werror (docs/embedding.md). Run by ctest:
#   cmake -DSRC=<source dir> -DCC=<C compiler> -DCXX=<C++ compiler or ""> -DTMP=<dir> -P test_headers.cmake
file(GLOB headers "${SRC}/systems/api/include/cumulus/*.h")
if(NOT headers)
  message(FATAL_ERROR "no public headers found under ${SRC}/systems/api/include/cumulus")
endif()
file(MAKE_DIRECTORY "${TMP}")
set(failed 0)
set(runs 0)
foreach(h ${headers})
  get_filename_component(name "${h}" NAME)
  foreach(std c99 c11)
    execute_process(COMMAND ${CC} -std=${std} -pedantic -Wall -Wextra -Werror -c
                            "-DCU_HEADER=\"${h}\"" "${SRC}/tests/unit/test_headers.c" -o "${TMP}/${name}.${std}.o"
                    RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
    math(EXPR runs "${runs} + 1")
    if(NOT rc EQUAL 0)
      message(SEND_ERROR "${name} does not compile alone as ${std}:\n${out}")
      set(failed 1)
    endif()
  endforeach()
  if(CXX)
    execute_process(COMMAND ${CXX} -std=c++11 -pedantic -Wall -Wextra -Werror -c
                            "-DCU_HEADER=\"${h}\"" "${SRC}/tests/unit/test_headers.cpp" -o "${TMP}/${name}.cxx.o"
                    RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
    math(EXPR runs "${runs} + 1")
    if(NOT rc EQUAL 0)
      message(SEND_ERROR "${name} does not compile alone as C++11:\n${out}")
      set(failed 1)
    endif()
  else()
    message(SEND_ERROR "no C++ compiler found: the C++ compile test cannot run")
  endif()
endforeach()
message(STATUS "header compile checks run: ${runs}")
