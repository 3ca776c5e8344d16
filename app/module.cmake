# The cumulus executable: main.c plus the command files each module appends to CU_APP_SOURCES.
add_executable(cumulus app/main.c ${CU_APP_SOURCES})
target_link_libraries(cumulus PRIVATE cumulus_systems cumulus_engine m Threads::Threads)
