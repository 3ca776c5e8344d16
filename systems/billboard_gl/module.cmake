# billboard_gl — the GL half of the cloud run time (only with CUMULUS_GL): the baked layers as
# engine/gfx textures (cloud_gpu_gl.c, shared with the embedding API) and the renderer's cloud
# source (cloud_source.c: systems/billboard's module as a systems/frame cu_cloud_source).
if(CUMULUS_GL)
  add_library(cu_billboard_gl STATIC
    systems/billboard_gl/cloud_source.c
    systems/billboard_gl/cloud_gpu_gl.c)
  cu_module_include(cu_billboard_gl systems/billboard_gl)
  target_link_libraries(cu_billboard_gl PUBLIC cu_billboard cu_frame cu_plan cu_scene cu_core PRIVATE cu_gfx)
  cu_add_test(test_runtime_gpu SOURCES tests/unit/test_runtime_gpu.c LIBS cu_billboard_gl PkgConfig::CJSON
              LABELS gfx TIMEOUT 600)
  cu_add_test(test_runtime_gpu_trim SOURCES tests/unit/test_mip_trim.c LIBS cu_billboard_gl cu_gfx
              LABELS gfx TIMEOUT 300)
endif()
