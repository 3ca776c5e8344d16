# test_report_sun_lag.cmake — `cumulus report --sun-lag` (docs/time_of_day.md §3) as a script reads it
# (cmake -P): OUT/sun_lag.md holds one row per lag (0.5, 1, 2, 4, 8 degrees), the mean error grows
# with the lag and is 0 for none of them; --sun-lag with --light-sweep exits 2.
# Usage: cmake -DCUMULUS=path/to/cumulus -DSCENE=scene.json -DTMP=scratch/dir -P test_report_sun_lag.cmake
file(REMOVE_RECURSE ${TMP})
execute_process(COMMAND ${CUMULUS} report ${SCENE} --sun-lag --out ${TMP}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "report --sun-lag: exit ${rc}\n${err}")
endif()
if(NOT EXISTS ${TMP}/sun_lag.md)
  message(FATAL_ERROR "report --sun-lag: no ${TMP}/sun_lag.md\n${out}")
endif()
file(STRINGS ${TMP}/sun_lag.md rows ENCODING UTF-8 REGEX "^  \\| [0-9.]+[^|0-9.]+\\| [0-9.]+ \\|")
list(LENGTH rows n)
if(NOT n EQUAL 5)
  message(FATAL_ERROR "report --sun-lag: ${n} rows, want 5\n${out}")
endif()
set(prev 0)
foreach(row ${rows})
  string(REGEX MATCH "^  \\| ([0-9.]+)[^|0-9.]+\\| ([0-9.]+) \\|" m "${row}")
  set(lag ${CMAKE_MATCH_1})
  set(mean ${CMAKE_MATCH_2})
  if(NOT mean GREATER prev)
    message(FATAL_ERROR "report --sun-lag: the mean error at ${lag}° (${mean}/255) is not above the smaller lag's (${prev})\n${out}")
  endif()
  set(prev ${mean})
endforeach()
execute_process(COMMAND ${CUMULUS} report ${SCENE} --sun-lag --light-sweep --out ${TMP}
                RESULT_VARIABLE rc OUTPUT_QUIET ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "--sun-lag")
  message(FATAL_ERROR "report --sun-lag --light-sweep: exit ${rc} (want 2 naming the flag)\n${err}")
endif()
