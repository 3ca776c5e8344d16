/* main.c — `cumulus`: dispatches to the registered subcommands (docs/contract.md §6).
 * With no arguments it runs the main job (the `demo` command) on the embedded default scene. */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "app/cli.h"
#include "core/log.h"
#include "core/util.h"

typedef struct command {
    const char *name, *usage, *summary;
    cu_command_fn fn;
} command;

cu_app_settings cu_app;

cu_path_policy cu_app_paths(void) {
    return (cu_path_policy){.assets_dir = cu_app.assets_dir, .contained = cu_app.paths_contained};
}

static command g_cmds[64];
static int g_ncmds;

void cu_command_register(const char *name, const char *usage, const char *summary, cu_command_fn fn) {
    if (g_ncmds < 64) g_cmds[g_ncmds++] = (command){name, usage, summary, fn};
}

void cu_cli_error(const char *cmd, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "cumulus %s: ", cmd);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static int cmp_cmd(const void *a, const void *b) {
    return strcmp(((const command *)a)->name, ((const command *)b)->name);
}

static void usage(FILE *f) {
    fprintf(f, "usage: cumulus [COMMAND [ARGS...]]\n\n"
               "With no command, runs the main job (bake the embedded default scene, fly over it,\n"
               "write cumulus-out/index.html).\n\ncommands:\n");
    for (int i = 0; i < g_ncmds; i++) fprintf(f, "  %-10s %s\n", g_cmds[i].name, g_cmds[i].summary);
    fprintf(f, "\n'cumulus COMMAND --help' shows a command's flags.\n"
               "global flags: --log-json (one JSON object per log line), --allow-any-path (accept absolute\n"
               "and climbing file names inside scripts and bake manifests)\n"
               "exit codes: 0 ok, 1 a check failed, 2 bad input, 3 internal or I/O failure\n");
}

static const char *flag_value(int argc, char **argv, int *i, const char *name) {
    if (strcmp(argv[*i], name) != 0) return NULL;
    if (*i + 1 >= argc) {
        fprintf(stderr, "cumulus %s: %s: missing value\n", argv[0], name);
        return (const char *)-1;
    }
    *i += 1;
    return argv[*i];
}

#define FLAG_PRELUDE()                                                 \
    const char *v = flag_value(argc, argv, i, name);                   \
    if (!v) return 0;                                                  \
    if (v == (const char *)-1) return -1

int cu_flag_int(int argc, char **argv, int *i, const char *name, int lo, int hi, int *out) {
    FLAG_PRELUDE();
    char *end;
    errno = 0;
    long x = strtol(v, &end, 10);
    if (errno || *end || end == v || x < lo || x > hi) {
        fprintf(stderr, "cumulus %s: %s: '%s' is not an integer in [%d, %d]\n", argv[0], name, v, lo, hi);
        return -1;
    }
    *out = (int)x;
    return 1;
}

int cu_flag_double(int argc, char **argv, int *i, const char *name, double lo, double hi, double *out) {
    FLAG_PRELUDE();
    char *end;
    errno = 0;
    double x = strtod(v, &end);
    if (errno || *end || end == v || !(x >= lo && x <= hi)) {
        fprintf(stderr, "cumulus %s: %s: '%s' is not a number in [%g, %g]\n", argv[0], name, v, lo, hi);
        return -1;
    }
    *out = x;
    return 1;
}

int cu_flag_str(int argc, char **argv, int *i, const char *name, const char **out) {
    FLAG_PRELUDE();
    *out = v;
    return 1;
}

int cu_flag_vec3(int argc, char **argv, int *i, const char *name, double out[3]) {
    FLAG_PRELUDE();
    const char *p = v;
    for (int k = 0; k < 3; k++) {
        char *end;
        errno = 0;
        double x = strtod(p, &end);
        if (errno || end == p || !(x > -1e12 && x < 1e12) || (k < 2 && *end != ',') || (k == 2 && *end)) {
            fprintf(stderr, "cumulus %s: %s: '%s' is not X,Y,Z (finite numbers)\n", argv[0], name, v);
            return -1;
        }
        out[k] = x;
        p = end + 1;
    }
    return 1;
}

int cu_flag_size(int argc, char **argv, int *i, const char *name, int *w, int *h) {
    FLAG_PRELUDE();
    char *end;
    long a = strtol(v, &end, 10);
    if (end == v || (*end != 'x' && *end != 'X')) goto bad;
    const char *p = end + 1;
    long b = strtol(p, &end, 10);
    if (end == p || *end || a < 1 || b < 1 || a > 16384 || b > 16384) goto bad;
    *w = (int)a;
    *h = (int)b;
    return 1;
bad:
    fprintf(stderr, "cumulus %s: %s: '%s' is not WxH with sides in [1, 16384]\n", argv[0], name, v);
    return -1;
}

int cu_flag_bool(char **argv, int *i, const char *name, bool *out) {
    if (strcmp(argv[*i], name) != 0) return 0;
    *out = true;
    return 1;
}

/* Can a new entry be made in the existing folder dir? A probe named after `path` is created and
 * removed; false with errno set when the OS refuses (read-only, /proc, no permission). */
static bool folder_takes_new(const char *dir, const char *path, bool as_dir) {
    char probe[4200];
    const char *slash = strrchr(path, '/');
    snprintf(probe, sizeof probe, "%s/%s.tmp.%ld", dir, slash ? slash + 1 : path, (long)getpid());
    if (as_dir) {
        if (mkdir(probe, 0755) != 0) return false;
        rmdir(probe);
        return true;
    }
    int fd = open(probe, O_WRONLY | O_CREAT | O_EXCL, 0644);
    if (fd < 0) return false;
    close(fd);
    unlink(probe);
    return true;
}

int cu_cli_check_out(const char *cmd, const char *flag, const char *path, int kind) {
    struct stat st;
    if (!path || !path[0]) {
        cu_cli_error(cmd, "%s: empty path", flag);
        return CU_EXIT_INPUT;
    }
    if (strlen(path) > 3000) {
        cu_cli_error(cmd, "%s: path longer than 3000 bytes", flag);
        return CU_EXIT_INPUT;
    }
    bool exists = stat(path, &st) == 0;
    if (kind == CU_OUT_FILE) {
        if (exists && S_ISDIR(st.st_mode)) {
            cu_cli_error(cmd, "%s: %s: is a folder, not a file", flag, path);
            return CU_EXIT_INPUT;
        }
        char dir[4096];
        cu_path_folder(path, dir, sizeof dir);
        if (stat(dir, &st) != 0) {
            cu_cli_error(cmd, "%s: %s: the folder %s does not exist", flag, path, dir);
            return CU_EXIT_INPUT;
        }
        if (!S_ISDIR(st.st_mode)) {
            cu_cli_error(cmd, "%s: %s: %s is not a folder", flag, path, dir);
            return CU_EXIT_INPUT;
        }
        if (!folder_takes_new(dir, path, false)) {
            cu_cli_error(cmd, "%s: %s: cannot create a file in %s: %s", flag, path, dir, strerror(errno));
            return CU_EXIT_INPUT;
        }
        return 0;
    }
    if (exists) {
        if (!S_ISDIR(st.st_mode)) {
            cu_cli_error(cmd, "%s: %s: exists and is not a folder", flag, path);
            return CU_EXIT_INPUT;
        }
        if (!folder_takes_new(path, "probe", false)) {
            cu_cli_error(cmd, "%s: %s: cannot create files in this folder: %s", flag, path, strerror(errno));
            return CU_EXIT_INPUT;
        }
        return 0;
    }
    /* Not there yet: the nearest existing ancestor must be a folder that takes a new one. */
    char up[4096];
    snprintf(up, sizeof up, "%s", path);
    for (;;) {
        char parent[4096];
        size_t l = strlen(up);
        while (l > 1 && up[l - 1] == '/') up[--l] = 0; /* "a/b/" is "a/b" */
        cu_path_folder(up, parent, sizeof parent);
        if (stat(parent, &st) == 0) {
            if (!S_ISDIR(st.st_mode)) {
                cu_cli_error(cmd, "%s: %s: %s is a file, not a folder", flag, path, parent);
                return CU_EXIT_INPUT;
            }
            if (!folder_takes_new(parent, up, true)) {
                cu_cli_error(cmd, "%s: %s: cannot create a folder in %s: %s", flag, path, parent, strerror(errno));
                return CU_EXIT_INPUT;
            }
            return 0;
        }
        if (!strcmp(parent, up) || !strcmp(parent, ".") || !strcmp(parent, "/")) return 0; /* mkdirs reports */
        snprintf(up, sizeof up, "%s", parent);
    }
}

int main(int argc, char **argv) {
    qsort(g_cmds, (size_t)g_ncmds, sizeof g_cmds[0], cmp_cmd);
    /* file names written inside input files (scripts, manifests) stay inside the
     * naming file's folder (core/util.h cu_path_policy, handed to each reader by cu_app_paths)
     * unless --allow-any-path is given anywhere. Names given on this command line are the
     * user's own and are never checked. */
    cu_app.paths_contained = true;
    /* The environment every command passes down (cli.h cu_app; the commands read the rest:
     * app/clouds.h). */
    cu_app.assets_dir = getenv("CUMULUS_ASSETS");
    const char *no_simd = getenv("CUMULUS_NO_SIMD");
    cu_app.generic_loop = no_simd && *no_simd && *no_simd != '0';
    /* issue 7: --log-json anywhere = one JSON object per log line / event (engine/assets/events.h) */
    for (int i = 1; i < argc;) {
        if (!strcmp(argv[i], "--log-json") || !strcmp(argv[i], "--allow-any-path")) {
            if (argv[i][2] == 'l') cu_log_set_json(true);
            else cu_app.paths_contained = false;
            memmove(&argv[i], &argv[i + 1], (size_t)(argc - i) * sizeof *argv); /* argv[argc] is NULL */
            argc--;
        } else {
            i++;
        }
    }
    if (argc < 2) {
        for (int i = 0; i < g_ncmds; i++)
            if (strcmp(g_cmds[i].name, "demo") == 0) {
                char *args[] = {"demo", NULL};
                return g_cmds[i].fn(1, args);
            }
        usage(stderr);
        return CU_EXIT_INPUT;
    }
    if (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h") || !strcmp(argv[1], "help")) {
        usage(stdout);
        return 0;
    }
    if (!strcmp(argv[1], "--version")) {
        printf("cumulus 0.1.0\n");
        return 0;
    }
    for (int i = 0; i < g_ncmds; i++) {
        if (strcmp(g_cmds[i].name, argv[1]) == 0) {
            if (argc > 2 && (!strcmp(argv[2], "--help") || !strcmp(argv[2], "-h"))) {
                printf("usage: cumulus %s %s\n%s\n", g_cmds[i].name, g_cmds[i].usage, g_cmds[i].summary);
                return 0;
            }
            return g_cmds[i].fn(argc - 1, argv + 1);
        }
    }
    fprintf(stderr, "cumulus: unknown command '%s'\n\n", argv[1]);
    usage(stderr);
    return CU_EXIT_INPUT;
}
