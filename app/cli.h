/* cli.h — the `cumulus` command registry and shared flag parsing (docs/contract.md §6).
 *
 * Each subcommand lives in its own file (app/cmd_<name>.c, listed by its module's module.cmake
 * in CU_APP_SOURCES) and registers itself with CU_COMMAND. A command returns an exit code of
 * docs/contract.md §6.3: 0 ok, 1 check failed, 2 bad input (message names the flag or file:line:col),
 * 3 internal or I/O failure.
 *
 * Flag parsing: cu_flag_* consume "--name VALUE" at argv[*i] and report errors as
 * "cumulus CMD: --name: ..." on stderr, returning false; the command then returns 2.
 */
#ifndef CU_CLI_H
#define CU_CLI_H

#include <stdbool.h>

#include "core/util.h"

typedef int (*cu_command_fn)(int argc, char **argv); /* argv[0] is the command name */

void cu_command_register(const char *name, const char *usage, const char *summary, cu_command_fn fn);

#define CU_COMMAND(ident, name, usage, summary)                                        \
    static int ident(int argc, char **argv);                                           \
    __attribute__((constructor)) static void ident##_register(void) {                 \
        cu_command_register(name, usage, summary, ident);                              \
    }                                                                                  \
    static int ident(int argc, char **argv)

/* The settings main reads once from the environment, before any command runs; the commands pass
 * them down in the libraries' descs (no library reads CUMULUS_* itself). */
typedef struct cu_app_settings {
    const char *assets_dir; /* $CUMULUS_ASSETS: the shipped assets tree (shaders, and the root a
                             * name in a shipped script may climb to); NULL: the libraries' default */
    bool generic_loop;      /* $CUMULUS_NO_SIMD=1: the bake's generic inner loop (cloud_bake/raycast.h) */
    bool paths_contained;   /* names inside scripts and manifests stay inside the asset root (true
                             * unless --allow-any-path, docs/reliability.md "Paths") */
} cu_app_settings;
extern cu_app_settings cu_app;
/* The path policy the commands give the readers of scripts and manifests: cu_app's assets_dir and
 * paths_contained. */
cu_path_policy cu_app_paths(void);

/* Print "cumulus <cmd>: <message>" to stderr. */
void cu_cli_error(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* If argv[*i] equals `name`, parse its value into *out (advancing *i) and return 1; on a bad or
 * missing value print an error naming the flag and return -1; return 0 if argv[*i] is another flag. */
int cu_flag_int(int argc, char **argv, int *i, const char *name, int lo, int hi, int *out);
int cu_flag_double(int argc, char **argv, int *i, const char *name, double lo, double hi, double *out);
int cu_flag_str(int argc, char **argv, int *i, const char *name, const char **out);
/* "X,Y,Z" */
int cu_flag_vec3(int argc, char **argv, int *i, const char *name, double out[3]);
/* "WxH" */
int cu_flag_size(int argc, char **argv, int *i, const char *name, int *w, int *h);
/* A bare switch such as --json. */
int cu_flag_bool(char **argv, int *i, const char *name, bool *out);

/* An output path given on the command line is checked before any work, so a bad one is
 * bad input (exit 2 naming the flag and the path), not an I/O failure after a long bake or render.
 * kind CU_OUT_FILE: a file to write (its folder must exist and take new files; the path must not
 * be a folder). CU_OUT_FOLDER: a folder that exists, or can be created below its nearest existing
 * ancestor. The check creates and removes a probe (path.tmp.<pid>, as cu_write_file_atomic would).
 * Returns 0, or prints "cumulus CMD: FLAG: PATH: why" and returns CU_EXIT_INPUT (2). */
enum { CU_OUT_FILE = 0, CU_OUT_FOLDER = 1 };
int cu_cli_check_out(const char *cmd, const char *flag, const char *path, int kind);

#endif
