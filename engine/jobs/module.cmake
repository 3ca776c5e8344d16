# Job system (docs/jobs.md): worker pool, priority queue, cancellation, completion queue.
add_library(cu_jobs STATIC
  engine/jobs/jobs.c)
cu_module_include(cu_jobs engine/jobs)
target_link_libraries(cu_jobs PUBLIC cu_core Threads::Threads)
cu_add_test(test_jobs SOURCES tests/unit/test_jobs.c LIBS cu_jobs LABELS tsan TIMEOUT 120)
