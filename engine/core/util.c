/* util.c — see util.h. */
#include "core/util.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

int cu_fault_io_countdown;
int cu_fault_io_errno;

const char *cu_assets_dir(const char *dir) { return dir && *dir ? dir : CUMULUS_SOURCE_DIR "/assets"; }

bool cu_fault_io_hit(void) {
    if (cu_fault_io_countdown <= 0) return false;
    if (--cu_fault_io_countdown == 0) {
        errno = cu_fault_io_errno ? cu_fault_io_errno : EIO;
        return true;
    }
    return false;
}

static bool fault_hit(void) { return cu_fault_io_hit(); }

char *cu_read_file(const char *path, size_t *size_out, size_t max_size, cu_error *err) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: cannot open: %s", path, strerror(errno));
        return NULL;
    }
    size_t cap = 4096, len = 0;
    char *buf = malloc(cap + 1);
    if (!buf) {
        fclose(f);
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
        return NULL;
    }
    for (;;) {
        if (len == cap) {
            if (max_size && cap >= max_size) {
                free(buf);
                fclose(f);
                cu_error_set(err, CU_EXIT_INPUT, "%s: file larger than the limit of %zu bytes", path, max_size);
                return NULL;
            }
            cap *= 2;
            char *nb = realloc(buf, cap + 1);
            if (!nb) {
                free(buf);
                fclose(f);
                cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
                return NULL;
            }
            buf = nb;
        }
        size_t n = fread(buf + len, 1, cap - len, f);
        len += n;
        if (n == 0) break;
    }
    int bad = ferror(f);
    fclose(f);
    if (bad) {
        free(buf);
        cu_error_set(err, CU_EXIT_IO, "%s: read error", path);
        return NULL;
    }
    if (max_size && len > max_size) {
        free(buf);
        cu_error_set(err, CU_EXIT_INPUT, "%s: file larger than the limit of %zu bytes", path, max_size);
        return NULL;
    }
    buf[len] = 0;
    if (size_out) *size_out = len;
    return buf;
}

cu_status cu_write_file_atomic(const char *path, const void *data, size_t size, cu_error *err) {
    char tmp[4096];
    int n = snprintf(tmp, sizeof tmp, "%s.tmp.%ld", path, (long)getpid());
    if (n < 0 || (size_t)n >= sizeof tmp) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: path too long", path);
        return CU_EXIT_INPUT;
    }
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) {
        cu_error_set(err, CU_EXIT_IO, "%s: cannot create: %s", path, strerror(errno)); /* the user's name, not tmp */
        return CU_EXIT_IO;
    }
    const char *p = data;
    size_t left = size;
    while (left > 0) {
        ssize_t w = fault_hit() ? -1 : write(fd, p, left);
        if (w < 0) {
            if (errno == EINTR) continue;
            cu_error_set(err, CU_EXIT_IO, "%s: write failed: %s", path, strerror(errno));
            close(fd);
            unlink(tmp);
            return CU_EXIT_IO;
        }
        p += w;
        left -= (size_t)w;
    }
    if (fault_hit() || fsync(fd) != 0) {
        cu_error_set(err, CU_EXIT_IO, "%s: fsync failed: %s", path, strerror(errno));
        close(fd);
        unlink(tmp);
        return CU_EXIT_IO;
    }
    if (close(fd) != 0) { /* some file systems (NFS) report a full disk only here */
        cu_error_set(err, CU_EXIT_IO, "%s: close failed: %s", path, strerror(errno));
        unlink(tmp);
        return CU_EXIT_IO;
    }
    if (fault_hit() || rename(tmp, path) != 0) {
        cu_error_set(err, CU_EXIT_IO, "%s: rename failed: %s", path, strerror(errno));
        unlink(tmp);
        return CU_EXIT_IO;
    }
    return 0;
}

int cu_remove_stale_temps(const char *path) {
    char dir[4096];
    cu_path_folder(path, dir, sizeof dir);
    const char *slash = strrchr(path, '/');
    const char *base = slash ? slash + 1 : path;
    size_t bl = strlen(base);
    DIR *d = opendir(dir);
    if (!d || !bl) {
        if (d) closedir(d);
        return 0;
    }
    int removed = 0;
    struct dirent *de;
    while ((de = readdir(d))) {
        const char *nm = de->d_name;
        if (strncmp(nm, base, bl) != 0 || strncmp(nm + bl, ".tmp.", 5) != 0) continue;
        char *end;
        errno = 0;
        long pid = strtol(nm + bl + 5, &end, 10);
        if (errno || *end || end == nm + bl + 5 || pid <= 0) continue;
        /* ESRCH: no such process. EPERM means it runs (as another user): keep its file. */
        if (pid == (long)getpid() || kill((pid_t)pid, 0) == 0 || errno != ESRCH) continue;
        char p[8192];
        snprintf(p, sizeof p, "%s/%s", dir, nm);
        if (unlink(p) == 0) removed++;
    }
    closedir(d);
    return removed;
}

cu_status cu_mkdirs(const char *path, cu_error *err) {
    char buf[4096];
    size_t len = strlen(path);
    if (len == 0 || len >= sizeof buf) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: bad directory path", path);
        return CU_EXIT_INPUT;
    }
    memcpy(buf, path, len + 1);
    for (size_t i = 1; i <= len; i++) {
        if (buf[i] == '/' || buf[i] == 0) {
            char c = buf[i];
            buf[i] = 0;
            if (mkdir(buf, 0755) != 0 && errno != EEXIST) {
                cu_error_set(err, CU_EXIT_IO, "%s: cannot create directory: %s", buf, strerror(errno));
                return CU_EXIT_IO;
            }
            buf[i] = c;
        }
    }
    struct stat st;
    if (stat(path, &st) != 0 || !S_ISDIR(st.st_mode)) {
        cu_error_set(err, CU_EXIT_IO, "%s: not a directory", path);
        return CU_EXIT_IO;
    }
    return 0;
}

bool cu_file_exists(const char *path) {
    struct stat st;
    return stat(path, &st) == 0;
}

void cu_path_join(char *dst, size_t cap, const char *dir, const char *name) {
    if (!dir || !*dir || name[0] == '/') snprintf(dst, cap, "%s", name);
    else snprintf(dst, cap, "%s%s%s", dir, dir[strlen(dir) - 1] == '/' ? "" : "/", name);
}

void cu_path_folder(const char *file, char *out, size_t cap) {
    if (!cap) return;
    const char *p = file ? file : "";
    const char *slash = strrchr(p, '/');
    if (!slash) snprintf(out, cap, ".");
    else if (slash == p) snprintf(out, cap, "/");
    else snprintf(out, cap, "%.*s", (int)(slash - p), p);
}

/* How many folders `folder` lies below the shipped assets tree `assets` (0 when it is not inside it):
 * the number of ".." a name written there may climb without leaving the asset root. Compared on
 * real paths, so "build/../assets/scripts" and a relative folder count the same. */
static int asset_root_depth(const char *assets, const char *folder) {
    char rf[PATH_MAX], rr[PATH_MAX], root[PATH_MAX];
    snprintf(root, sizeof root, "%s", cu_assets_dir(assets));
    if (!realpath(folder, rf) || !realpath(root, rr)) return 0;
    size_t n = strlen(rr);
    if (strncmp(rf, rr, n) != 0 || (rf[n] != '/' && rf[n] != 0) || !strcmp(rr, "/")) return 0;
    int depth = 0;
    for (const char *p = rf + n; *p; p++)
        if (*p == '/' && p[1] && p[1] != '/') depth++;
    return depth;
}

cu_status cu_path_resolve(const char *folder, const char *name, const char *kind, bool allow_any, char *out,
                          size_t cap, cu_error *err) {
    return cu_path_resolve_in(NULL, folder, name, kind, allow_any, out, cap, err);
}

cu_status cu_path_resolve_in(const char *assets_dir, const char *folder, const char *name, const char *kind,
                             bool allow_any, char *out, size_t cap, cu_error *err) {
    if (cap) out[0] = 0;
    if (!kind) kind = "file";
    if (!name || !name[0]) {
        cu_error_set(err, CU_EXIT_INPUT, "path: empty file name");
        return CU_EXIT_INPUT;
    }
    bool absolute = name[0] == '/';
    if (absolute && !allow_any) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: absolute paths are refused in a %s (use --allow-any-path)", name, kind);
        return CU_EXIT_INPUT;
    }
    size_t nlen = strlen(name);
    char norm[4096];
    if (nlen >= sizeof norm) {
        cu_error_set(err, CU_EXIT_INPUT, "%.64s...: path longer than %zu bytes", name, sizeof norm - 1);
        return CU_EXIT_INPUT;
    }
    const char *dir = folder && folder[0] ? folder : ".";
    /* ".." that may climb above the folder, staying in the asset root; looked up only when a
     * name needs it (realpath costs a few system calls). */
    int climb = -1;
    size_t len = 0;
    int depth = 0, ups = 0; /* real segments kept; leading ".." kept */
    const char *p = name;
    while (*p) {
        while (*p == '/') p++;
        if (!*p) break;
        const char *q = p;
        while (*q && *q != '/') q++;
        size_t sl = (size_t)(q - p);
        if (sl == 1 && p[0] == '.') {
            /* "." changes nothing */
        } else if (sl == 2 && p[0] == '.' && p[1] == '.') {
            if (depth > 0) {
                while (len > 0 && norm[len - 1] != '/') len--; /* pop the last real segment */
                if (len > 0) len--;
                depth--;
            } else if (absolute) {
                /* "/.." is "/" */
            } else {
                if (climb < 0) climb = allow_any ? 1 << 30 : asset_root_depth(assets_dir, dir);
                if (ups >= climb) {
                    if (climb > 0)
                        cu_error_set(err, CU_EXIT_INPUT, "%s: path leaves the asset root (use --allow-any-path)", name);
                    else if (!folder || !folder[0])
                        cu_error_set(err, CU_EXIT_INPUT, "%s: path leaves the current folder (use --allow-any-path)", name);
                    else
                        cu_error_set(err, CU_EXIT_INPUT, "%s: path leaves the %s's folder (use --allow-any-path)", name,
                                     kind);
                    return CU_EXIT_INPUT;
                }
                if (len) norm[len++] = '/';
                memcpy(norm + len, "..", 2);
                len += 2;
                ups++;
            }
        } else {
            if (len) norm[len++] = '/';
            memcpy(norm + len, p, sl);
            len += sl;
            depth++;
        }
        p = q;
    }
    norm[len] = 0;
    if (depth == 0) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: names a folder, not a file", name);
        return CU_EXIT_INPUT;
    }
    int n;
    if (absolute) n = snprintf(out, cap, "/%s", norm);
    else if (!strcmp(dir, ".")) n = snprintf(out, cap, "%s", norm);
    else if (!strcmp(dir, "/")) n = snprintf(out, cap, "/%s", norm);
    else n = snprintf(out, cap, "%s/%s", dir, norm);
    if (n < 0 || (size_t)n >= cap) {
        if (cap) out[0] = 0;
        cu_error_set(err, CU_EXIT_INPUT, "%s: resolved path does not fit in %zu bytes", name, cap);
        return CU_EXIT_INPUT;
    }
    return 0;
}

static double clock_seconds(clockid_t id) {
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

double cu_wall_seconds(void) { return clock_seconds(CLOCK_MONOTONIC); }
double cu_process_cpu_seconds(void) { return clock_seconds(CLOCK_PROCESS_CPUTIME_ID); }
double cu_thread_cpu_seconds(void) { return clock_seconds(CLOCK_THREAD_CPUTIME_ID); }

bool cu_grow(void **p, size_t *cap, size_t need, size_t elem, size_t first, size_t max) {
    if (need <= *cap) return true;
    if (max && need > max) return false;
    size_t nc = *cap ? *cap : first ? first : 1;
    while (nc < need) {
        if (nc > SIZE_MAX / 2) return false;
        nc *= 2;
    }
    if (max && nc > max) nc = max;
    if (elem && nc > SIZE_MAX / elem) return false;
    void *np = realloc(*p, nc * elem);
    if (!np) return false;
    *p = np;
    *cap = nc;
    return true;
}

int cu_cpu_count(void) {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : (int)n;
}

typedef struct pf_shared {
    atomic_int next;
    int n;
    cu_parallel_fn fn;
    void *ctx;
} pf_shared;

typedef struct pf_arg {
    pf_shared *sh;
    int thread;
} pf_arg;

static void *pf_worker(void *p) {
    pf_arg *a = p;
    for (;;) {
        int i = atomic_fetch_add(&a->sh->next, 1);
        if (i >= a->sh->n) break;
        a->sh->fn(a->sh->ctx, i, a->thread);
    }
    return NULL;
}

void cu_parallel_for(int n, int threads, cu_parallel_fn fn, void *ctx) {
    if (n <= 0) return;
    if (threads <= 0) threads = cu_cpu_count();
    if (threads > n) threads = n;
    if (threads > 256) threads = 256;
    pf_shared sh;
    atomic_init(&sh.next, 0);
    sh.n = n;
    sh.fn = fn;
    sh.ctx = ctx;
    if (threads == 1) {
        for (int i = 0; i < n; i++) fn(ctx, i, 0);
        return;
    }
    pthread_t tid[256];
    pf_arg args[256];
    int started = 0;
    for (int t = 1; t < threads; t++) {
        args[t].sh = &sh;
        args[t].thread = t;
        if (pthread_create(&tid[t], NULL, pf_worker, &args[t]) != 0) break;
        started = t;
    }
    args[0].sh = &sh;
    args[0].thread = 0;
    pf_worker(&args[0]);
    for (int t = 1; t <= started; t++) pthread_join(tid[t], NULL);
}
