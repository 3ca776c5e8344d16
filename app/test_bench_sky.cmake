# test_bench_sky.cmake — `cumulus bench sky --json` (docs/sky_scale.md) as a script reads it (cmake -P):
# one JSON object with the documented keys, values that agree with each other, a bad flag exits 2.
# Small: 12 clouds, --small-bake, 3 frames (the figures in docs/sky_scale.md come from full runs).
# Usage: cmake -DCUMULUS=path/to/cumulus -DTMP=scratch/dir -P test_bench_sky.cmake
# read_keys(WHAT JSON KEY...): each KEY of the JSON object into the variable KEY of the caller; a
# missing key is an error naming WHAT and the key.
function(read_keys what json)
  foreach(key ${ARGN})
    string(JSON v ERROR_VARIABLE e GET "${json}" ${key})
    if(e)
      message(SEND_ERROR "${what}: no key '${key}' (${e})\n${json}")
    endif()
    set(${key} "${v}" PARENT_SCOPE)
  endforeach()
endfunction()

file(MAKE_DIRECTORY ${TMP})
execute_process(COMMAND ${CUMULUS} bench sky --clouds 12 --small-bake --frames 3 --json
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err WORKING_DIRECTORY ${TMP})
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "bench sky --json: exit ${rc}\n${err}")
endif()
string(STRIP "${out}" out)
read_keys("bench sky --json" "${out}" clouds templates sets shared empty_ms sky_ms fps ratio cpu_ms draw_ms shadows_ms quads gpu_bytes bake_s
            templates_bake_s width height frames direct_ms cached fly_ms turn_ms cache_p99 turn_p99)
string(JSON kind TYPE "${out}" clouds)
if(NOT kind STREQUAL "NUMBER")
  message(SEND_ERROR "clouds is ${kind}, not a number")
endif()
if(NOT clouds EQUAL 12 OR NOT templates EQUAL 7 OR NOT width EQUAL 1280 OR NOT height EQUAL 720 OR NOT frames EQUAL 3)
  message(SEND_ERROR "bench sky --json: clouds ${clouds}, templates ${templates}, ${width}x${height}, ${frames} frames\n${out}")
endif()
math(EXPR drawn "${sets} + ${shared}")
if(sets LESS 1 OR sets GREATER 7 OR NOT drawn EQUAL 12)
  message(SEND_ERROR "bench sky --json: ${sets} sets + ${shared} shared is not the 12 clouds (1..7 sets)\n${out}")
endif()
if(quads LESS 1 OR quads GREATER 12 OR gpu_bytes LESS 1)
  message(SEND_ERROR "bench sky --json: ${quads} quads, ${gpu_bytes} GPU bytes\n${out}")
endif()
# the far-cloud cache (docs/sky_scale.md §5): used on the static camera, within its bounds there
# (99th percentile 2/255) and turning in place (6/255)
if(cached LESS 1 OR cache_p99 GREATER 2 OR cache_p99 LESS 0 OR turn_p99 GREATER 6 OR turn_p99 LESS 0)
  message(SEND_ERROR "bench sky --json: far-cloud cache: ${cached} quads cached, p99 ${cache_p99} static, ${turn_p99} turning\n${out}")
endif()
# the moving cameras (docs/sky_scale.md §5 "A moving camera"): the slices' keys, within the moving
# bounds (99th percentile 6/255) and consistent (a frame that drew slices drew at least one)
read_keys("bench sky --json" "${out}" fly_build_frames fly_slices fly_cached fly_p99 fly_turn_builds fly_turn_build_frames fly_turn_slices
            fly_turn_p99 fly_ratio fly_turn_ratio cache_slices fly_builds)
if(fly_p99 LESS 0 OR fly_p99 GREATER 6 OR fly_turn_p99 LESS 0 OR fly_turn_p99 GREATER 6 OR fly_slices GREATER 4
   OR fly_turn_slices GREATER 4 OR NOT cache_slices EQUAL 4 OR fly_builds LESS fly_build_frames
   OR fly_turn_builds LESS fly_turn_build_frames)
  message(SEND_ERROR "bench sky --json: moving: p99 ${fly_p99} / ${fly_turn_p99}, slices ${fly_slices} / ${fly_turn_slices} "
                     "of ${cache_slices}, builds ${fly_builds} in ${fly_build_frames} frames\n${out}")
endif()
# the bake times are differences of two makes (with and without clouds): a small bake may be lost in
# the noise of the cloudless make, and is then printed as 0, never as a negative time
if(sky_ms LESS_EQUAL 0 OR empty_ms LESS_EQUAL 0 OR bake_s LESS 0 OR templates_bake_s LESS 0)
  message(SEND_ERROR "bench sky --json: frame times must be > 0, bake times >= 0\n${out}")
endif()
# fps = 1000 / sky_ms, ratio = sky_ms / empty_ms, sky_ms = cpu_ms + draw_ms (CMake has integer math only)
find_program(PY python3)
if(PY)
  execute_process(COMMAND ${PY} -c "import json,sys; d=json.loads(sys.argv[1]); assert abs(d['fps']-1000/d['sky_ms'])<0.01*d['fps'], 'fps'; assert abs(d['ratio']-d['sky_ms']/d['empty_ms'])<0.01, 'ratio'; assert abs(d['draw_ms']+d['cpu_ms']-d['sky_ms'])<0.01, 'split'"
                          "${out}" RESULT_VARIABLE prc ERROR_VARIABLE perr)
  if(NOT prc EQUAL 0)
    message(SEND_ERROR "bench sky --json: figures disagree: ${perr}\n${out}")
  endif()
endif()
execute_process(COMMAND ${CUMULUS} bench sky --clouds 0 RESULT_VARIABLE rc2 ERROR_VARIABLE err2 OUTPUT_QUIET)
if(NOT rc2 EQUAL 2 OR NOT err2 MATCHES "--clouds")
  message(SEND_ERROR "bench sky --clouds 0: exit ${rc2}, expected 2 naming the flag\n${err2}")
endif()
execute_process(COMMAND ${CUMULUS} bench sky --cache-slices 5 RESULT_VARIABLE rc3 ERROR_VARIABLE err3 OUTPUT_QUIET)
if(NOT rc3 EQUAL 2 OR NOT err3 MATCHES "--cache-slices")
  message(SEND_ERROR "bench sky --cache-slices 5: exit ${rc3}, expected 2 naming the flag\n${err3}")
endif()
# mip trimming and the layers' main-thread time (docs/sky_scale.md §2, §1): resident bytes within
# the full chains' bytes, the layers made counted
read_keys("bench sky --json" "${out}" gpu_bytes_resident gpu_bytes_full layers_made main_layer_ms)
if(gpu_bytes_resident LESS 1 OR gpu_bytes_resident GREATER gpu_bytes_full OR gpu_bytes_full GREATER gpu_bytes
   OR layers_made LESS 1)
  message(SEND_ERROR "bench sky --json: resident ${gpu_bytes_resident}, full ${gpu_bytes_full}, most ${gpu_bytes}, "
                     "${layers_made} layers made\n${out}")
endif()
# a start from a bake folder (docs/sky_scale.md §3): --cache DIR bakes the field into DIR the first
# time and loads it the second; --load-async starts it again in the background mode from DIR: every
# view the folder holds arrives, over at least one frame
file(REMOVE_RECURSE ${TMP}/sky-cache)
foreach(pass cold warm)
  execute_process(COMMAND ${CUMULUS} bench sky --clouds 12 --small-bake --frames 3 --no-templates --cache ${TMP}/sky-cache
                          --load-async --json
                  RESULT_VARIABLE rc OUTPUT_VARIABLE wout ERROR_VARIABLE err WORKING_DIRECTORY ${TMP})
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "bench sky --cache (${pass}): exit ${rc}\n${err}")
  endif()
endforeach()
read_keys("bench sky --cache --json" "${wout}" views_loaded load_main_ms load_wall_ms async_frames async_views async_first_ms async_frame_max_ms)
if(views_loaded LESS 1 OR NOT async_views EQUAL views_loaded OR async_frames LESS 1)
  message(SEND_ERROR "bench sky --cache: ${views_loaded} views loaded, ${async_views} in the background over "
                     "${async_frames} frames\n${wout}")
endif()
# layer pools (docs/sky_scale.md "Layer pools"): the direct frame's draws and binds, and the pools'
# bytes: those of the slices in use are exactly the module's resident layers (la-rgtc: every layer
# is a slice), the rest is counted as spare
read_keys("bench sky --json" "${out}" cloud_draws cloud_binds layer_pools pool_arrays pool_slices pool_slices_used pool_bytes pool_spare_bytes)
math(EXPR pool_used_bytes "${pool_bytes} - ${pool_spare_bytes}")
if(cloud_draws LESS 1 OR cloud_draws GREATER quads OR cloud_binds LESS 1 OR pool_arrays LESS 1
   OR pool_slices_used GREATER pool_slices OR NOT pool_used_bytes EQUAL gpu_bytes_resident)
  message(SEND_ERROR "bench sky --json: ${cloud_draws} draws, ${cloud_binds} binds for ${quads} quads; ${pool_arrays} pool "
                     "arrays, ${pool_slices_used} of ${pool_slices} slices, ${pool_used_bytes} bytes in use against "
                     "${gpu_bytes_resident} resident\n${out}")
endif()
