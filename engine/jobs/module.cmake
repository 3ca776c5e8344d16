# Job system (docs/jobs.md): worker pool, priority queue, cancellation, completion queue.
add_library(cu_jobs OBJECT
  engine/jobs/jobs.c)
target_link_libraries(cu_jobs PUBLIC Threads::Threads)
cu_add_test(test_jobs SOURCES tests/unit/test_jobs.c LIBS cu_jobs LABELS tsan TIMEOUT 120)
