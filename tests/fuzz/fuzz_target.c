/* fuzz_target.c — the libFuzzer target of every fuzzer (docs/reliability.md): one input through the entry
 * point cu_fuzz_target_entry, one function of fuzz_entry.h named by the one-line file fuzz.cmake
 * writes for each target, so the fuzzers and test_fuzz_regressions share their entry points and
 * nothing else is repeated (or compiled) per target. */
#include <stddef.h>
#include <stdint.h>

#include "core/log.h"
#include "tests/fuzz/fuzz_entry.h"

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerInitialize(int *argc, char ***argv) {
    (void)argc;
    (void)argv;
    cu_log_set_level(CU_LOG_ERROR); /* warnings about unknown keys would flood the fuzzer's output */
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    cu_fuzz_target_entry(data, size);
    return 0;
}
