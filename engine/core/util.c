/* util.c — see util.h. */
#include "core/util.h"

#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

int cu_fault_io_countdown;

static bool fault_hit(void) {
    if (cu_fault_io_countdown <= 0) return false;
    if (--cu_fault_io_countdown == 0) {
        errno = EIO;
        return true;
    }
    return false;
}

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
        cu_error_set(err, CU_EXIT_IO, "%s: cannot create: %s", tmp, strerror(errno));
        return CU_EXIT_IO;
    }
    const char *p = data;
    size_t left = size;
    while (left > 0) {
        ssize_t w = fault_hit() ? -1 : write(fd, p, left);
        if (w < 0) {
            if (errno == EINTR) continue;
            cu_error_set(err, CU_EXIT_IO, "%s: write failed: %s", tmp, strerror(errno));
            close(fd);
            unlink(tmp);
            return CU_EXIT_IO;
        }
        p += w;
        left -= (size_t)w;
    }
    if (fault_hit() || fsync(fd) != 0) {
        cu_error_set(err, CU_EXIT_IO, "%s: fsync failed: %s", tmp, strerror(errno));
        close(fd);
        unlink(tmp);
        return CU_EXIT_IO;
    }
    close(fd);
    if (fault_hit() || rename(tmp, path) != 0) {
        cu_error_set(err, CU_EXIT_IO, "%s: rename failed: %s", path, strerror(errno));
        unlink(tmp);
        return CU_EXIT_IO;
    }
    return 0;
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

double cu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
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
