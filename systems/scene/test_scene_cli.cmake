# test_scene_cli.cmake — the `cumulus scene` command line as outside scripts see it (cmake -P).
# Usage: cmake -DCUMULUS=path/to/cumulus -DSRC=source/root -DTMP=scratch/dir -P test_scene_cli.cmake
# Checks exit codes and the exact "file:line:col:" prefix on stderr, that `format` reproduces the
# canonical asset files, and that docs/scene.md holds exactly what `cumulus scene schema` prints.
set(failures 0)
macro(fail msg)
  message(SEND_ERROR "${msg}")
  math(EXPR failures "${failures} + 1")
endmacro()

function(expect_rc rc)
  execute_process(COMMAND ${CUMULUS} ${ARGN} RESULT_VARIABLE got OUTPUT_VARIABLE out ERROR_VARIABLE err
                  WORKING_DIRECTORY ${SRC}/tests/data/scenes)
  set(LAST_OUT "${out}" PARENT_SCOPE)
  set(LAST_ERR "${err}" PARENT_SCOPE)
  if(NOT got STREQUAL "${rc}")
    message(SEND_ERROR "cumulus ${ARGN}: exit ${got}, expected ${rc}\n${err}")
  endif()
endfunction()

# Malformed scenes: exit 2, message starts with file:line:col.
foreach(pair
    "syntax_error.json=4:3" "wrong_type.json=4:34" "missing_key.json=6:48" "out_of_range.json=5:15"
    "not_finite.json=5:59" "bad_version.json=2:14" "duplicate_names.json=7:14" "duplicate_key.json=6:3"
    "zero_sun.json=3:24" "bad_enum.json=4:14" "field_unknown_template.json=6:45")
  string(REPLACE "=" ";" kv "${pair}")
  list(GET kv 0 file)
  list(GET kv 1 where)
  expect_rc(2 scene check ${file})
  string(FIND "${LAST_ERR}" "${file}:${where}: " at)
  if(NOT at EQUAL 0)
    message(SEND_ERROR "scene check ${file}: stderr does not start with ${file}:${where}: \n${LAST_ERR}")
  endif()
endforeach()

# Warnings do not fail a check.
expect_rc(0 scene check unknown_key.json)
string(FIND "${LAST_ERR}" "unknown_key.json:5:45: unknown key 'colour'" at)
if(at LESS 0)
  message(SEND_ERROR "unknown key warning missing:\n${LAST_ERR}")
endif()

# Usage errors name the flag or argument.
expect_rc(2 scene)
expect_rc(2 scene frobnicate)
expect_rc(2 scene check)
expect_rc(2 scene check default --bogus)
expect_rc(2 scene format default --out)
expect_rc(2 scene check no_such_file.json)
expect_rc(0 scene check default)

# format reproduces every canonical asset, to stdout and through --out.
file(GLOB assets ${SRC}/assets/scenes/*.json)
foreach(a ${assets})
  file(READ ${a} want)
  expect_rc(0 scene format ${a})
  if(NOT LAST_OUT STREQUAL want)
    message(SEND_ERROR "scene format ${a}: output differs from the file")
  endif()
endforeach()
file(MAKE_DIRECTORY ${TMP})
expect_rc(0 scene format default --out ${TMP}/default.json)
file(READ ${TMP}/default.json got)
file(READ ${SRC}/assets/scenes/default.json want)
if(NOT got STREQUAL want)
  message(SEND_ERROR "scene format default --out: differs from assets/scenes/default.json")
endif()

# The schema section of docs/scene.md is the command's output.
expect_rc(0 scene schema)
file(READ ${SRC}/docs/scene.md doc)
string(FIND "${doc}" "<!-- schema:begin -->\n" b)
string(FIND "${doc}" "<!-- schema:end -->" e)
if(b LESS 0 OR e LESS 0)
  message(SEND_ERROR "docs/scene.md lacks the schema markers")
else()
  string(LENGTH "<!-- schema:begin -->\n" mlen)
  math(EXPR b "${b} + ${mlen}")
  math(EXPR n "${e} - ${b}")
  string(SUBSTRING "${doc}" ${b} ${n} section)
  if(NOT section STREQUAL LAST_OUT)
    message(SEND_ERROR "docs/scene.md is out of date: paste the output of `cumulus scene schema` between the markers")
  endif()
endif()
