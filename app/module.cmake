# The cumulus executable: main.c, the shared commands, and the command files each module appends
# to CU_APP_SOURCES in its own module.cmake.
add_executable(cumulus app/main.c app/cmd_render.c app/cmd_bench.c ${CU_APP_SOURCES})
target_link_libraries(cumulus PRIVATE cumulus_systems cumulus_engine m Threads::Threads)
# The editor sits above the systems: only the executable links it (nothing else reaches editor/).
if(TARGET cu_editor)
  target_link_libraries(cumulus PRIVATE cu_editor)
endif()
