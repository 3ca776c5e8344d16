/* fuzz_edit_script.c — libFuzzer target (issue 13): one input through cu_fuzz_edit_script (fuzz_entry.h). */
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
    cu_fuzz_edit_script(data, size);
    return 0;
}
