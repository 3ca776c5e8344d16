# The cumulus executable: main.c, the shared commands, and the command files each module appends
# to CU_APP_SOURCES in its own module.cmake.
add_executable(cumulus app/main.c app/cmd_render.c app/cmd_bench.c ${CU_APP_SOURCES})
target_link_libraries(cumulus PRIVATE cumulus_systems cumulus_engine m Threads::Threads)
