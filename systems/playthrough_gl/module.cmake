# playthrough_gl — the real playthrough host (only with CUMULUS_GL): a headless systems/frame
# session draws each frame with the cloud source its desc names (docs/playthrough.md).
if(CUMULUS_GL)
  add_library(cu_playthrough_gl STATIC systems/playthrough_gl/play_host_gl.c)
  cu_module_include(cu_playthrough_gl systems/playthrough_gl)
  target_link_libraries(cu_playthrough_gl PUBLIC cu_playthrough cu_frame PRIVATE cu_jobs cu_core)
endif()
