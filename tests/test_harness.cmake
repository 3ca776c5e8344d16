# test_harness.cmake — the exit status and closing line of a test executable (cmake -P).
# Usage: cmake -DBIN=path/to/test_harness -DSKIP_STATUS=77 -DCASE=no_match|skip|fail|grow -P test_harness.cmake
#   no_match  a filter that matches no case exits 2 and names the filter
#   skip      a run whose selected cases all skipped exits SKIP_STATUS and counts them as skipped;
#             one skip among passing cases exits 0
#   fail      a failed check wins over a skip in the same case: exit 1
#   grow      more than 1024 registered cases all run
function(expect rc_want what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 60)
  if(NOT rc STREQUAL "${rc_want}")
    message(FATAL_ERROR "${what}: exit ${rc}, expected ${rc_want}\nstdout: ${out}\nstderr: ${err}")
  endif()
  set(LAST_ERR "${err}" PARENT_SCOPE)
  message(STATUS "ok: ${what} (exit ${rc})")
endfunction()

function(expect_text text)
  string(FIND "${LAST_ERR}" "${text}" at)
  if(at LESS 0)
    message(FATAL_ERROR "stderr lacks \"${text}\":\n${LAST_ERR}")
  endif()
endfunction()

if(CASE STREQUAL "no_match")
  expect(2 "a filter matching nothing" ${BIN} no_case_has_this_name)
  expect_text("no case matches the filter \"no_case_has_this_name\"")
elseif(CASE STREQUAL "skip")
  expect(${SKIP_STATUS} "only a skipping case" ${BIN} harness_skips)
  expect_text("skip harness_skips")
  expect_text("0/1 cases passed, 1 skipped")
  expect(0 "a skip among passing cases" ${BIN} harness_)
  expect_text("1/3 cases passed, 2 skipped")
elseif(CASE STREQUAL "fail")
  expect(1 "a failed check, then a skip" ${CMAKE_COMMAND} -E env CU_TEST_HARNESS_FAIL=1 ${BIN} harness_fail_then_skip)
  expect_text("FAIL harness_fail_then_skip")
  expect_text("0/1 cases passed, 0 skipped")
elseif(CASE STREQUAL "grow")
  expect(0 "1101 registered cases" ${BIN} many_)
  expect_text("ok   many_zz_all_ran")
  expect_text("1101/1101 cases passed, 0 skipped")
else()
  message(FATAL_ERROR "unknown CASE '${CASE}'")
endif()
