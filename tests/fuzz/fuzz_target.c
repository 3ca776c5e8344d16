/* fuzz_target.c — the libFuzzer target of every fuzzer (docs/reliability.md): one input through the entry
 * point CU_FUZZ_ENTRY of fuzz_entry.h, compiled once per target by fuzz.cmake
 * (-DCU_FUZZ_ENTRY=cu_fuzz_<target>), so the fuzzers and test_fuzz_regressions share their entry
 * points and nothing else is repeated per target. */
#include <stddef.h>
#include <stdint.h>

#include "core/log.h"
#include "tests/fuzz/fuzz_entry.h"

#ifndef CU_FUZZ_ENTRY
#error "CU_FUZZ_ENTRY must name the fuzz_entry.h function of this target"
#endif

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerInitialize(int *argc, char ***argv) {
    (void)argc;
    (void)argv;
    cu_log_set_level(CU_LOG_ERROR); /* warnings about unknown keys would flood the fuzzer's output */
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    CU_FUZZ_ENTRY(data, size);
    return 0;
}
