# test_gfx_cli.cmake — `cumulus render --mode billboard` and `cumulus view` as scripts call them.
# Inputs: CUMULUS (the executable), SRC (source tree), TMP (scratch folder), XVFB_RUN (optional).
file(REMOVE_RECURSE ${TMP})
file(MAKE_DIRECTORY ${TMP})
set(SCENE ${SRC}/assets/scenes/terrain_only.json)
set(NODISP ${CMAKE_COMMAND} -E env --unset=DISPLAY --unset=WAYLAND_DISPLAY)

function(expect rc_want what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 120)
  if(NOT rc STREQUAL "${rc_want}")
    message(FATAL_ERROR "${what}: exit ${rc}, expected ${rc_want}\nstdout: ${out}\nstderr: ${err}")
  endif()
  set(LAST_ERR "${err}" PARENT_SCOPE)
  message(STATUS "ok: ${what} (exit ${rc})")
endfunction()

function(expect_png path)
  if(NOT EXISTS ${path})
    message(FATAL_ERROR "missing ${path}")
  endif()
  file(READ ${path} head LIMIT 8 HEX)
  if(NOT head STREQUAL "89504e470d0a1a0a")
    message(FATAL_ERROR "${path} is not a PNG (${head})")
  endif()
endfunction()

# headless render without any display, and the clouds-alone float output
expect(0 "render --mode billboard without a display"
       ${NODISP} ${CUMULUS} render ${SCENE} --mode billboard --size 161x91 --eye -4500,900,-3500 --look 0,0,0
       --out ${TMP}/render.png --float ${TMP}/render)
expect_png(${TMP}/render.png)
foreach(f render.pfm render_alpha.pfm)
  if(NOT EXISTS ${TMP}/${f})
    message(FATAL_ERROR "missing ${TMP}/${f}")
  endif()
endforeach()
# (the embedded default scene is left out here: its clouds are baked first, which takes ~20 s)

# view: no display → frames are drawn headless when asked for; otherwise exit 3 naming the reason
expect(0 "view --frames without a display (headless)"
       ${NODISP} ${CUMULUS} view ${SCENE} --size 96x54 --frames 2 --screenshot ${TMP}/view_headless.png)
expect_png(${TMP}/view_headless.png)
expect(3 "view without a display" ${NODISP} ${CUMULUS} view ${SCENE})
if(NOT LAST_ERR MATCHES "no display")
  message(FATAL_ERROR "view without a display: message does not say why: ${LAST_ERR}")
endif()

# bench frame: a one-cloud scene gets 7 copies (printed) so the target line counts 8 baked clouds;
# it runs headless and writes its last frame where it runs (numbers are not checked: a benchmark)
execute_process(COMMAND ${NODISP} ${CUMULUS} bench frame ${SRC}/assets/scenes/single_cloud.json --size 160x90 --frames 2
                WORKING_DIRECTORY ${TMP} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 300)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "bench frame: exit ${rc}\n${out}\n${err}")
endif()
foreach(want "added cloud" "sky \\+ terrain \\+ 8 baked clouds:" "target >= 60 fps \\(sky \\+ terrain \\+ 8 clouds, baked\\)"
        "cloud pass: 8 quads" "machine: ")
  if(NOT out MATCHES "${want}")
    message(FATAL_ERROR "bench frame: no \"${want}\" in\n${out}")
  endif()
endforeach()
expect_png(${TMP}/bench_frame.png)
message(STATUS "ok: bench frame (8 baked clouds, headless)")
expect(2 "bench frame --bogus" ${NODISP} ${CUMULUS} bench frame --bogus)

# bad input → exit 2 naming the flag
expect(2 "view --frames 0" ${NODISP} ${CUMULUS} view ${SCENE} --frames 0)
if(NOT LAST_ERR MATCHES "--frames")
  message(FATAL_ERROR "view --frames 0: message does not name the flag: ${LAST_ERR}")
endif()
expect(2 "view --size 0x5" ${NODISP} ${CUMULUS} view ${SCENE} --size 0x5 --frames 1)
expect(2 "view --bogus" ${NODISP} ${CUMULUS} view --bogus)
expect(2 "view --time 25" ${NODISP} ${CUMULUS} view ${SCENE} --time 25 --frames 1)
expect(2 "view --day 0" ${NODISP} ${CUMULUS} view ${SCENE} --day 0 --frames 1)
expect(2 "render --size 10" ${NODISP} ${CUMULUS} render ${SCENE} --mode billboard --size 10 --out ${TMP}/x.png)

# the window under Xvfb
if(XVFB_RUN)
  expect(0 "view in a window under Xvfb"
         ${XVFB_RUN} -a ${CUMULUS} view ${SCENE} --size 160x90 --frames 3 --screenshot ${TMP}/view_window.png)
  expect_png(${TMP}/view_window.png)
endif()

# ESC quits the window (xdotool sends the key to it)
find_program(XDOTOOL xdotool)
if(XVFB_RUN AND XDOTOOL)
  expect(0 "view quits on ESC" ${XVFB_RUN} -a sh ${SRC}/engine/gfx/test_view_escape.sh ${CUMULUS} ${SCENE})
  # [ and ] move the time of day (docs/time_of_day.md); the title shows it
  expect(0 "view time of day keys" ${XVFB_RUN} -a sh ${SRC}/engine/gfx/test_view_time.sh ${CUMULUS} ${SCENE})
endif()

# no GL context at all (glvnd finds no EGL vendor): exit 3 with the reason, no crash
expect(3 "render with no EGL driver"
       ${CMAKE_COMMAND} -E env --unset=DISPLAY --unset=WAYLAND_DISPLAY __EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent.json
       ${CUMULUS} render ${SCENE} --mode billboard --size 32x18 --out ${TMP}/noegl.png)
if(NOT LAST_ERR MATCHES "EGL: no headless OpenGL")
  message(FATAL_ERROR "render with no EGL driver: message does not say why: ${LAST_ERR}")
endif()
