/* disk_cache.c — see disk_cache.h. The record file is the commit point: everything before its
 * rename is invisible, everything after it is complete. Fault injection (docs/reliability.md) goes through
 * core/util's cu_fault_io_countdown: the data files and the record are written with
 * cu_write_file_atomic (its write/fsync/rename points), and this file adds the folder fsync and
 * mkdir as further points, so a test can fail every step of a put in turn. */
#include "assets/disk_cache.h"

#include <cjson/cJSON.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "assets/events.h"
#include "core/util.h"

#define RECORD_MAX_BYTES (1u << 24)
#define FILE_MAX_BYTES ((uint64_t)1 << 40)
#define STALE_AGE_S (24 * 3600)

struct cu_disk_cache {
    char dir[CU_CACHE_PATH_MAX];
    cu_disk_cache_desc desc;
    pthread_mutex_t lock;          /* stats */
    cu_disk_cache_stats st;
};

/* Process-wide, because several cache objects of one process may share a folder: */
static atomic_uint g_seq;                                        /* data folder names */
static pthread_mutex_t g_commit_lock = PTHREAD_MUTEX_INITIALIZER; /* record temp names are path.tmp.<pid> */
static pthread_rwlock_t g_put_lock = PTHREAD_RWLOCK_INITIALIZER;  /* puts shared; clean and gc exclusive,
                                                                     so this pid's leftovers are stale */

/* ---- small helpers ----------------------------------------------------------------------------- */

uint64_t cu_cache_fnv1a64(const void *data, size_t n, uint64_t h) {
    const unsigned char *p = data;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ull;
    }
    return h;
}

/* The same countdown (and errno) as cu_write_file_atomic, for the steps this file does itself. */
static bool fault_hit(void) { return cu_fault_io_hit(); }

static bool fmt_ok(char *dst, size_t cap, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static bool fmt_ok(char *dst, size_t cap, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(dst, cap, fmt, ap);
    va_end(ap);
    return n >= 0 && (size_t)n < cap;
}

static bool name_ok(const char *s) {
    if (!s || !*s) return false;
    size_t n = strlen(s);
    if (n >= CU_CACHE_NAME_MAX || !strcmp(s, ".") || !strcmp(s, "..")) return false;
    for (size_t i = 0; i < n; i++) {
        char ch = s[i];
        if (!((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '.' ||
              ch == '_' || ch == '-'))
            return false;
    }
    /* ".tmp." marks temporaries; a file so named would look like one. */
    return strstr(s, ".tmp.") == NULL;
}

static bool parse_hex64(const char *s, uint64_t *out) {
    uint64_t v = 0;
    for (int i = 0; i < 16; i++) {
        char ch = s[i];
        int d;
        if (ch >= '0' && ch <= '9') d = ch - '0';
        else if (ch >= 'a' && ch <= 'f') d = ch - 'a' + 10;
        else return false;
        v = v << 4 | (uint64_t)d;
    }
    if (s[16] != 0 && s[16] != '_') return false;
    *out = v;
    return true;
}

/* "<16 hex>_<level>.json" → hash, level. */
static bool parse_record_name(const char *name, uint64_t *hash, int *level) {
    if (strlen(name) != 23 || !parse_hex64(name, hash) || name[16] != '_') return false;
    if (name[17] < '0' || name[17] >= '0' + CU_CACHE_LEVELS) return false;
    if (strcmp(name + 18, ".json") != 0) return false;
    *level = name[17] - '0';
    return true;
}

/* "<16 hex>_<level>.<pid>-<seq>" → hash, level, pid. */
static bool parse_data_name(const char *name, uint64_t *hash, int *level, long *pid) {
    if (strlen(name) < 21 || !parse_hex64(name, hash) || name[16] != '_') return false;
    if (name[17] < '0' || name[17] >= '0' + CU_CACHE_LEVELS || name[18] != '.') return false;
    char *end;
    long p = strtol(name + 19, &end, 10);
    if (end == name + 19 || *end != '-' || p <= 0) return false;
    char *end2;
    unsigned long s = strtoul(end + 1, &end2, 10);
    (void)s;
    if (end2 == end + 1 || *end2 != 0) return false;
    *level = name[17] - '0';
    *pid = p;
    return true;
}

static void record_path(const cu_disk_cache *c, uint64_t hash, int level, char *dst, size_t cap) {
    fmt_ok(dst, cap, "%s/%016" PRIx64 "_%d.json", c->dir, hash, level);
}

static bool pid_alive(long pid) {
    if (pid <= 0) return false;
    if (kill((pid_t)pid, 0) == 0) return true;
    return errno == EPERM;
}

/* Remove a data folder (flat; one level of subfolders tolerated). */
static void remove_tree_depth(const char *path, int depth) {
    struct stat sb;
    if (lstat(path, &sb) != 0) return;
    if (!S_ISDIR(sb.st_mode)) {
        unlink(path);
        return;
    }
    DIR *dh = opendir(path);
    if (dh) {
        struct dirent *de;
        char p[CU_CACHE_PATH_MAX + 128];
        while ((de = readdir(dh))) {
            if (!strcmp(de->d_name, ".") || !strcmp(de->d_name, "..")) continue;
            if (!fmt_ok(p, sizeof p, "%s/%s", path, de->d_name)) continue;
            if (depth > 0) remove_tree_depth(p, depth - 1);
            else unlink(p);
        }
        closedir(dh);
    }
    rmdir(path);
}
static void remove_tree(const char *path) { remove_tree_depth(path, 2); }

static int fsync_dir(const char *path) {
    int fd = open(path, O_RDONLY | O_DIRECTORY);
    if (fd < 0) return -1;
    int r = fsync(fd);
    close(fd);
    return r;
}

static void touch_now(const char *path) {
    struct timespec ts[2];
    clock_gettime(CLOCK_REALTIME, &ts[0]);
    ts[1] = ts[0];
    utimensat(AT_FDCWD, path, ts, 0);
}

/* Streaming size + FNV-1a 64 of a file; false when it cannot be read. */
static bool file_checksum(const char *path, uint64_t *size, uint64_t *sum) {
    int fd = open(path, O_RDONLY);
    if (fd < 0) return false;
    unsigned char buf[1 << 16];
    uint64_t h = CU_CACHE_FNV_OFFSET, n = 0;
    for (;;) {
        ssize_t r = read(fd, buf, sizeof buf);
        if (r < 0) {
            if (errno == EINTR) continue;
            close(fd);
            return false;
        }
        if (r == 0) break;
        h = cu_cache_fnv1a64(buf, (size_t)r, h);
        n += (uint64_t)r;
    }
    close(fd);
    *size = n;
    *sum = h;
    return true;
}

/* ---- records ------------------------------------------------------------------------------------ */

void cu_cache_entry_free(cu_cache_entry *e) {
    if (!e) return;
    free(e->files);
    e->files = NULL;
    e->file_count = 0;
}

static bool json_u64(const cJSON *o, uint64_t *out) {
    if (!cJSON_IsNumber(o)) return false;
    double v = o->valuedouble;
    if (!(v >= 0 && v <= 9007199254740992.0) || v != (double)(uint64_t)v) return false;
    *out = (uint64_t)v;
    return true;
}

cu_status cu_disk_cache_parse_record(const char *text, size_t len, cu_cache_entry *e, char *data_dir, size_t cap,
                                     cu_error *err) {
    memset(e, 0, sizeof *e);
    if (!text || len == 0) {
        cu_error_set(err, CU_EXIT_INPUT, "empty record");
        return CU_EXIT_INPUT;
    }
    cJSON *root = cJSON_ParseWithLength(text, len);
    if (!root) {
        cu_error_set(err, CU_EXIT_INPUT, "record is not JSON");
        return CU_EXIT_INPUT;
    }
    const char *why = NULL;
    uint64_t layout = 0, format = 0, level = 0, hash = 0;
    const cJSON *hs = cJSON_GetObjectItemCaseSensitive(root, "hash");
    const cJSON *dd = cJSON_GetObjectItemCaseSensitive(root, "data");
    const cJSON *files = cJSON_GetObjectItemCaseSensitive(root, "files");
    long pid;
    uint64_t dh;
    int dl;
    if (!cJSON_IsObject(root)) why = "record is not an object";
    else if (!json_u64(cJSON_GetObjectItemCaseSensitive(root, "layout"), &layout) || layout != CU_DISK_CACHE_LAYOUT)
        why = "unknown layout";
    else if (!json_u64(cJSON_GetObjectItemCaseSensitive(root, "format"), &format) || format > 1000000)
        why = "bad format";
    else if (!json_u64(cJSON_GetObjectItemCaseSensitive(root, "level"), &level) || level >= CU_CACHE_LEVELS)
        why = "bad level";
    else if (!cJSON_IsString(hs) || strlen(hs->valuestring) != 16 || !parse_hex64(hs->valuestring, &hash))
        why = "bad hash";
    else if (!cJSON_IsString(dd) || !parse_data_name(dd->valuestring, &dh, &dl, &pid) || dh != hash ||
             dl != (int)level || strlen(dd->valuestring) >= cap)
        why = "bad data folder";
    else if (!cJSON_IsArray(files) || cJSON_GetArraySize(files) < 1 || cJSON_GetArraySize(files) > CU_CACHE_MAX_FILES)
        why = "bad file list";
    if (!why) {
        int n = cJSON_GetArraySize(files);
        e->files = calloc((size_t)n, sizeof *e->files);
        if (!e->files) why = "out of memory";
        const cJSON *it;
        int i = 0;
        cJSON_ArrayForEach(it, files) {
            if (why) break;
            const cJSON *nm = cJSON_GetObjectItemCaseSensitive(it, "name");
            const cJSON *ck = cJSON_GetObjectItemCaseSensitive(it, "fnv1a64");
            cu_cache_file_info *fi = &e->files[i];
            if (!cJSON_IsString(nm) || !name_ok(nm->valuestring)) why = "bad file name";
            else if (!json_u64(cJSON_GetObjectItemCaseSensitive(it, "size"), &fi->size)) why = "bad file size";
            else if (!cJSON_IsString(ck) || strlen(ck->valuestring) != 16 || !parse_hex64(ck->valuestring, &fi->checksum))
                why = "bad checksum";
            else {
                snprintf(fi->name, sizeof fi->name, "%s", nm->valuestring);
                for (int k = 0; k < i && !why; k++)
                    if (!strcmp(e->files[k].name, fi->name)) why = "duplicate file name";
            }
            i++;
        }
        e->file_count = n;
    }
    if (!why) {
        e->hash = hash;
        e->level = (int)level;
        e->format = (int)format;
        snprintf(data_dir, cap, "%s", dd->valuestring);
    }
    cJSON_Delete(root);
    if (why) {
        cu_cache_entry_free(e);
        cu_error_set(err, CU_EXIT_INPUT, "%s", why);
        return CU_EXIT_INPUT;
    }
    return 0;
}

/* Read and parse the record of (hash, level). Returns 0 (ok), 1 (no record), 2 (bad record); *e is
 * empty (nothing to free) unless 0 is returned. */
static int load_record(const cu_disk_cache *c, const char *rpath, cu_cache_entry *e, char *data_name, size_t cap,
                       char **text_out, cu_error *why) {
    memset(e, 0, sizeof *e);
    size_t len = 0;
    cu_error rerr;
    char *text = cu_read_file(rpath, &len, RECORD_MAX_BYTES, &rerr);
    if (!text) {
        if (!cu_file_exists(rpath)) return 1;
        cu_error_set(why, CU_EXIT_IO, "unreadable record: %s", rerr.msg);
        return 2;
    }
    (void)c;
    cu_status st = cu_disk_cache_parse_record(text, len, e, data_name, cap, why);
    if (text_out) *text_out = text;
    else free(text);
    return st ? 2 : 0;
}

/* ---- open/close --------------------------------------------------------------------------------- */

void cu_disk_cache_default_dir(char *dst, size_t cap) {
    const char *x = getenv("XDG_CACHE_HOME");
    const char *h = getenv("HOME");
    if (x && x[0] == '/') snprintf(dst, cap, "%s/cumulus", x);
    else if (h && h[0] == '/') snprintf(dst, cap, "%s/.cache/cumulus", h);
    else snprintf(dst, cap, "/tmp/cumulus-cache-%ld", (long)getuid());
}

typedef struct scan_item {
    uint64_t hash;
    int level;
    uint64_t bytes;
    struct timespec used;
    bool bad;
} scan_item;

/* List the committed entries (records) with their sizes and last use. *items is malloc'd. */
static int scan_entries(cu_disk_cache *c, scan_item **items) {
    *items = NULL;
    DIR *dh = opendir(c->dir);
    if (!dh) return 0;
    int n = 0, cap = 0;
    struct dirent *de;
    while ((de = readdir(dh))) {
        uint64_t hash;
        int level;
        if (!parse_record_name(de->d_name, &hash, &level)) continue;
        if (n == cap) {
            cap = cap ? cap * 2 : 64;
            scan_item *ni = realloc(*items, (size_t)cap * sizeof *ni);
            if (!ni) break;
            *items = ni;
        }
        scan_item *it = &(*items)[n++];
        memset(it, 0, sizeof *it);
        it->hash = hash;
        it->level = level;
        char rpath[CU_CACHE_PATH_MAX + 64], data[128], dpath[CU_CACHE_PATH_MAX + 256];
        record_path(c, hash, level, rpath, sizeof rpath);
        cu_cache_entry e;
        struct stat sb;
        if (load_record(c, rpath, &e, data, sizeof data, NULL, NULL) != 0 || e.hash != hash || e.level != level) {
            it->bad = true;
            if (stat(rpath, &sb) == 0) it->bytes = (uint64_t)sb.st_size;
            continue;
        }
        for (int i = 0; i < e.file_count; i++) it->bytes += e.files[i].size;
        cu_cache_entry_free(&e);
        if (stat(rpath, &sb) == 0) it->bytes += (uint64_t)sb.st_size;
        fmt_ok(dpath, sizeof dpath, "%s/%s", c->dir, data);
        if (stat(dpath, &sb) == 0) it->used = sb.st_mtim;
        else it->bad = true;
    }
    closedir(dh);
    return n;
}

cu_disk_cache *cu_disk_cache_open(const cu_disk_cache_desc *d, cu_error *err) {
    cu_disk_cache_desc desc = d ? *d : (cu_disk_cache_desc){0};
    cu_disk_cache *c = calloc(1, sizeof *c);
    if (!c) {
        cu_error_set(err, CU_EXIT_IO, "CACHE: out of memory");
        return NULL;
    }
    if (desc.dir && desc.dir[0]) snprintf(c->dir, sizeof c->dir, "%s", desc.dir);
    else cu_disk_cache_default_dir(c->dir, sizeof c->dir);
    size_t dl = strlen(c->dir);
    while (dl > 1 && c->dir[dl - 1] == '/') c->dir[--dl] = 0;
    if (dl > CU_CACHE_PATH_MAX - 200) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: cache folder path too long", c->dir);
        free(c);
        return NULL;
    }
    desc.dir = c->dir;
    if (desc.max_bytes == 0) desc.max_bytes = (uint64_t)2 << 30;
    if (desc.format == 0) desc.format = 1;
    c->desc = desc;
    if (cu_mkdirs(c->dir, err)) {
        if (err) err->status = CU_EXIT_IO;
        free(c);
        return NULL;
    }
    pthread_mutex_init(&c->lock, NULL);
    if (!desc.no_clean) cu_disk_cache_clean(c);
    scan_item *items;
    int n = scan_entries(c, &items);
    for (int i = 0; i < n; i++) c->st.bytes += items[i].bytes;
    c->st.entries = n;
    free(items);
    return c;
}

void cu_disk_cache_close(cu_disk_cache *c) {
    if (!c) return;
    pthread_mutex_destroy(&c->lock);
    free(c);
}

const char *cu_disk_cache_dir(const cu_disk_cache *c) { return c->dir; }
cu_disk_cache_desc cu_disk_cache_query_desc(const cu_disk_cache *c) { return c->desc; }

cu_disk_cache_stats cu_disk_cache_query_stats(cu_disk_cache *c) {
    pthread_mutex_lock(&c->lock);
    cu_disk_cache_stats s = c->st;
    pthread_mutex_unlock(&c->lock);
    return s;
}

/* ---- put ---------------------------------------------------------------------------------------- */

static cu_status put_locked(cu_disk_cache *c, uint64_t hash, int level, const cu_cache_file *files, int n,
                            uint64_t *new_bytes, uint64_t *old_bytes, bool *replaced, cu_error *err) {
    char data[128], dpath[CU_CACHE_PATH_MAX + 128], p[CU_CACHE_PATH_MAX + 256];
    bool made = false;
    fmt_ok(dpath, sizeof dpath, "%s", c->dir); /* what an injected mkdir failure names */
    if (fault_hit()) goto mkdir_failed;
    /* A fresh name: the sequence number is per process (two cache objects of one process may share
     * a folder), and an existing folder is never reused (it may be another object's entry). */
    for (int attempt = 0; attempt < 64 && !made; attempt++) {
        unsigned seq = atomic_fetch_add(&g_seq, 1);
        fmt_ok(data, sizeof data, "%016" PRIx64 "_%d.%ld-%u", hash, level, (long)getpid(), seq);
        fmt_ok(dpath, sizeof dpath, "%s/%s", c->dir, data);
        made = mkdir(dpath, 0755) == 0;
        if (!made && errno == ENOENT && cu_mkdirs(c->dir, NULL) == 0) made = mkdir(dpath, 0755) == 0; /* folder removed under us */
        if (!made && errno != EEXIST) break;
    }
mkdir_failed:
    if (!made) {
        cu_error_set(err, CU_EXIT_IO, "%s: cannot create the entry folder: %s", dpath, strerror(errno));
        return CU_EXIT_IO;
    }
    cJSON *root = cJSON_CreateObject();
    cJSON_AddNumberToObject(root, "layout", CU_DISK_CACHE_LAYOUT);
    cJSON_AddNumberToObject(root, "format", c->desc.format);
    char hex[17];
    snprintf(hex, sizeof hex, "%016" PRIx64, hash);
    cJSON_AddStringToObject(root, "hash", hex);
    cJSON_AddNumberToObject(root, "level", level);
    cJSON_AddStringToObject(root, "data", data);
    cJSON *arr = cJSON_AddArrayToObject(root, "files");
    cu_status st = 0;
    uint64_t total = 0;
    for (int i = 0; i < n && !st; i++) {
        const void *bytes = files[i].data;
        size_t size = files[i].size;
        char *owned = NULL;
        if (!bytes) {
            owned = cu_read_file(files[i].path, &size, (size_t)FILE_MAX_BYTES, err);
            if (!owned) {
                st = CU_EXIT_IO;
                if (err) err->status = CU_EXIT_IO;
                break;
            }
            bytes = owned;
        }
        fmt_ok(p, sizeof p, "%s/%s", dpath, files[i].name);
        st = cu_write_file_atomic(p, bytes, size, err);
        char ck[17];
        snprintf(ck, sizeof ck, "%016" PRIx64, cu_cache_fnv1a64(bytes, size, CU_CACHE_FNV_OFFSET));
        free(owned);
        cJSON *f = cJSON_CreateObject();
        cJSON_AddStringToObject(f, "name", files[i].name);
        cJSON_AddNumberToObject(f, "size", (double)size);
        cJSON_AddStringToObject(f, "fnv1a64", ck);
        cJSON_AddItemToArray(arr, f);
        total += size;
    }
    if (!st && (fault_hit() || fsync_dir(dpath) != 0)) {
        cu_error_set(err, CU_EXIT_IO, "%s: fsync of the entry folder failed: %s", dpath, strerror(errno));
        st = CU_EXIT_IO;
    }
    char *text = st ? NULL : cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    if (!st && !text) {
        cu_error_set(err, CU_EXIT_IO, "CACHE: out of memory for the record");
        st = CU_EXIT_IO;
    }
    if (st) {
        free(text);
        remove_tree(dpath);
        return st;
    }
    /* Commit: replace the record. The lock keeps two threads of this process from sharing the
     * record's temporary name (cu_write_file_atomic uses path.tmp.<pid>). */
    char rpath[CU_CACHE_PATH_MAX + 64], old_data[128] = "";
    record_path(c, hash, level, rpath, sizeof rpath);
    pthread_mutex_lock(&g_commit_lock);
    cu_cache_entry old;
    if (load_record(c, rpath, &old, old_data, sizeof old_data, NULL, NULL) == 0) {
        *replaced = true;
        for (int i = 0; i < old.file_count; i++) *old_bytes += old.files[i].size;
        cu_cache_entry_free(&old);
    } else {
        old_data[0] = 0;
        struct stat sb;
        if (stat(rpath, &sb) == 0) *replaced = true;
    }
    st = cu_write_file_atomic(rpath, text, strlen(text), err);
    pthread_mutex_unlock(&g_commit_lock);
    *new_bytes = total + strlen(text);
    free(text);
    if (st) {
        remove_tree(dpath);
        return st;
    }
    fsync_dir(c->dir); /* best effort: the rename is done; durability across power loss */
    if (old_data[0] && strcmp(old_data, data) != 0) {
        fmt_ok(p, sizeof p, "%s/%s", c->dir, old_data);
        remove_tree(p);
    }
    return 0;
}

static uint64_t gc_locked(cu_disk_cache *c, uint64_t max_bytes, bool protect, uint64_t phash, int plevel);

cu_status cu_disk_cache_put(cu_disk_cache *c, uint64_t hash, int level, const cu_cache_file *files, int n,
                            cu_error *err) {
    if (level < 0 || level >= CU_CACHE_LEVELS || n < 1 || n > CU_CACHE_MAX_FILES || !files) {
        cu_error_set(err, CU_EXIT_INPUT, "CACHE: bad put (level %d, %d files)", level, n);
        return CU_EXIT_INPUT;
    }
    for (int i = 0; i < n; i++) {
        if (!name_ok(files[i].name) || (!files[i].data && !files[i].path) || (files[i].data == NULL && files[i].size)) {
            cu_error_set(err, CU_EXIT_INPUT, "CACHE: bad file %d ('%s') in put", i, files[i].name ? files[i].name : "");
            return CU_EXIT_INPUT;
        }
        for (int k = 0; k < i; k++)
            if (!strcmp(files[k].name, files[i].name)) {
                cu_error_set(err, CU_EXIT_INPUT, "CACHE: file '%s' twice in put", files[i].name);
                return CU_EXIT_INPUT;
            }
    }
    uint64_t nb = 0, ob = 0;
    bool replaced = false;
    pthread_rwlock_rdlock(&g_put_lock);
    cu_status st = put_locked(c, hash, level, files, n, &nb, &ob, &replaced, err);
    pthread_rwlock_unlock(&g_put_lock);
    pthread_mutex_lock(&c->lock);
    if (st) {
        c->st.put_failures++;
    } else {
        c->st.puts++;
        c->st.bytes = c->st.bytes + nb >= ob ? c->st.bytes + nb - ob : 0;
        if (!replaced) c->st.entries++;
    }
    bool over = !st && c->st.bytes > c->desc.max_bytes;
    pthread_mutex_unlock(&c->lock);
    if (st) {
        CU_ERROR("CACHE", "put %016" PRIx64 "_%d failed: %s", hash, level, err ? err->msg : "");
        return st;
    }
    if (!c->desc.quiet)
        CU_EVENT(CU_EV_CACHE_PUT, CU_EVF_HASH("hash", hash), CU_EVF_INT("level", level), CU_EVF_INT("files", n),
                 CU_EVF_INT("bytes", (int64_t)nb));
    if (over) {
        pthread_rwlock_wrlock(&g_put_lock);
        gc_locked(c, c->desc.max_bytes, true, hash, level);
        pthread_rwlock_unlock(&g_put_lock);
    }
    return 0;
}

/* ---- get ---------------------------------------------------------------------------------------- */

static void remove_entry_files(cu_disk_cache *c, const char *rpath, const char *data_name) {
    if (data_name && data_name[0]) {
        char p[CU_CACHE_PATH_MAX + 256];
        if (fmt_ok(p, sizeof p, "%s/%s", c->dir, data_name)) remove_tree(p);
    }
    unlink(rpath);
}

cu_cache_result cu_disk_cache_get(cu_disk_cache *c, uint64_t hash, int level, cu_cache_entry *e) {
    memset(e, 0, sizeof *e);
    if (level < 0 || level >= CU_CACHE_LEVELS) return CU_CACHE_MISS;
    char rpath[CU_CACHE_PATH_MAX + 64];
    record_path(c, hash, level, rpath, sizeof rpath);
    cu_error why;
    cu_error_clear(&why);
    for (int attempt = 0; attempt < 3; attempt++) {
        char data[128] = "";
        char *text = NULL;
        cu_cache_entry ent;
        int r = load_record(c, rpath, &ent, data, sizeof data, &text, &why);
        if (r == 1) {
            free(text);
            pthread_mutex_lock(&c->lock);
            c->st.misses++;
            pthread_mutex_unlock(&c->lock);
            if (!c->desc.quiet) CU_EVENT(CU_EV_CACHE_MISS, CU_EVF_HASH("hash", hash), CU_EVF_INT("level", level));
            return CU_CACHE_MISS;
        }
        bool bad = r != 0;
        if (!bad && (ent.hash != hash || ent.level != level)) {
            cu_error_set(&why, CU_EXIT_INPUT, "record names another entry");
            bad = true;
        }
        if (!bad && ent.format != c->desc.format) {
            /* A record of another format version: stale, not corrupt. */
            cu_cache_entry_free(&ent);
            free(text);
            remove_entry_files(c, rpath, data);
            pthread_mutex_lock(&c->lock);
            if (c->st.entries > 0) c->st.entries--;
            c->st.misses++;
            pthread_mutex_unlock(&c->lock);
            CU_INFO("CACHE", "%016" PRIx64 "_%d: format %d, not %d: removed", hash, level, ent.format, c->desc.format);
            if (!c->desc.quiet) CU_EVENT(CU_EV_CACHE_MISS, CU_EVF_HASH("hash", hash), CU_EVF_INT("level", level));
            return CU_CACHE_MISS;
        }
        char dpath[CU_CACHE_PATH_MAX + 128];
        if (!bad) fmt_ok(dpath, sizeof dpath, "%s/%s", c->dir, data);
        for (int i = 0; !bad && i < ent.file_count; i++) {
            char p[CU_CACHE_PATH_MAX + 256];
            fmt_ok(p, sizeof p, "%s/%s", dpath, ent.files[i].name);
            struct stat sb;
            uint64_t size = 0, sum = 0;
            if (stat(p, &sb) != 0) {
                cu_error_set(&why, CU_EXIT_IO, "%s: missing", ent.files[i].name);
                bad = true;
            } else if ((uint64_t)sb.st_size != ent.files[i].size) {
                cu_error_set(&why, CU_EXIT_IO, "%s: size %lld, recorded %" PRIu64, ent.files[i].name,
                             (long long)sb.st_size, ent.files[i].size);
                bad = true;
            } else if (!file_checksum(p, &size, &sum) || size != ent.files[i].size || sum != ent.files[i].checksum) {
                cu_error_set(&why, CU_EXIT_IO, "%s: checksum mismatch", ent.files[i].name);
                bad = true;
            }
        }
        if (!bad) {
            free(text);
            touch_now(dpath);
            *e = ent;
            fmt_ok(e->dir, sizeof e->dir, "%s", dpath);
            pthread_mutex_lock(&c->lock);
            c->st.hits++;
            pthread_mutex_unlock(&c->lock);
            if (!c->desc.quiet) CU_EVENT(CU_EV_CACHE_HIT, CU_EVF_HASH("hash", hash), CU_EVF_INT("level", level));
            return CU_CACHE_HIT;
        }
        cu_cache_entry_free(&ent);
        /* A writer may have replaced the entry while we read it: look again before judging. */
        size_t len2 = 0;
        char *text2 = cu_read_file(rpath, &len2, RECORD_MAX_BYTES, NULL);
        bool changed = (text == NULL) != (text2 == NULL) || (text && text2 && strcmp(text, text2) != 0);
        free(text2);
        if (changed && attempt < 2) {
            free(text);
            continue;
        }
        free(text);
        remove_entry_files(c, rpath, data);
        pthread_mutex_lock(&c->lock);
        if (c->st.entries > 0) c->st.entries--;
        c->st.corrupt++;
        c->st.misses++;
        pthread_mutex_unlock(&c->lock);
        CU_WARN("CACHE", "%s: corrupt entry (%s): removed", rpath, why.msg);
        CU_EVENT(CU_EV_CACHE_CORRUPT, CU_EVF_HASH("hash", hash), CU_EVF_INT("level", level), CU_EVF_STR("why", why.msg));
        if (!c->desc.quiet) CU_EVENT(CU_EV_CACHE_MISS, CU_EVF_HASH("hash", hash), CU_EVF_INT("level", level));
        return CU_CACHE_CORRUPT;
    }
    return CU_CACHE_MISS;
}

cu_cache_result cu_disk_cache_get_best(cu_disk_cache *c, uint64_t hash, cu_cache_entry *e) {
    memset(e, 0, sizeof *e);
    unsigned levels = cu_disk_cache_levels(c, hash);
    cu_cache_result worst = CU_CACHE_MISS;
    for (int l = 0; l < CU_CACHE_LEVELS; l++) {
        if (!(levels & (1u << l))) continue;
        cu_cache_result r = cu_disk_cache_get(c, hash, l, e);
        if (r == CU_CACHE_HIT) return r;
        if (r == CU_CACHE_CORRUPT) worst = r;
    }
    if (!levels) {
        pthread_mutex_lock(&c->lock);
        c->st.misses++;
        pthread_mutex_unlock(&c->lock);
        if (!c->desc.quiet) CU_EVENT(CU_EV_CACHE_MISS, CU_EVF_HASH("hash", hash), CU_EVF_INT("level", -1));
    }
    return worst;
}

void cu_cache_entry_path(const cu_cache_entry *e, const char *name, char *dst, size_t cap) {
    snprintf(dst, cap, "%s/%s", e->dir, name);
}

cu_status cu_cache_entry_read(const cu_cache_entry *e, const char *name, void **data, size_t *size, cu_error *err) {
    *data = NULL;
    *size = 0;
    const cu_cache_file_info *fi = NULL;
    for (int i = 0; i < e->file_count && !fi; i++)
        if (!strcmp(e->files[i].name, name)) fi = &e->files[i];
    if (!fi) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: no file '%s' in the entry", e->dir, name);
        return CU_EXIT_INPUT;
    }
    char p[CU_CACHE_PATH_MAX + 128];
    fmt_ok(p, sizeof p, "%s/%s", e->dir, name);
    size_t n = 0;
    char *buf = cu_read_file(p, &n, (size_t)fi->size + 1, err);
    if (!buf) {
        if (err) err->status = CU_EXIT_IO;
        return CU_EXIT_IO;
    }
    if ((uint64_t)n != fi->size || cu_cache_fnv1a64(buf, n, CU_CACHE_FNV_OFFSET) != fi->checksum) {
        free(buf);
        cu_error_set(err, CU_EXIT_IO, "%s: does not match its cache record", p);
        return CU_EXIT_IO;
    }
    *data = buf;
    *size = n;
    return 0;
}

cu_status cu_disk_cache_adopt(cu_disk_cache *c, uint64_t hash, int level, cu_error *err) {
    if (level < 0 || level >= CU_CACHE_LEVELS) {
        cu_error_set(err, CU_EXIT_INPUT, "CACHE: bad level %d", level);
        return CU_EXIT_INPUT;
    }
    char rpath[CU_CACHE_PATH_MAX + 64], data[128] = "", dpath[CU_CACHE_PATH_MAX + 128];
    record_path(c, hash, level, rpath, sizeof rpath);
    pthread_mutex_lock(&g_commit_lock);
    cu_cache_entry e;
    cu_error why;
    if (load_record(c, rpath, &e, data, sizeof data, NULL, &why) != 0 || e.hash != hash || e.level != level) {
        pthread_mutex_unlock(&g_commit_lock);
        cu_error_set(err, CU_EXIT_INPUT, "%s: no valid entry to adopt", rpath);
        return CU_EXIT_INPUT;
    }
    fmt_ok(dpath, sizeof dpath, "%s/%s", c->dir, data);
    cJSON *root = cJSON_CreateObject();
    cJSON_AddNumberToObject(root, "layout", CU_DISK_CACHE_LAYOUT);
    cJSON_AddNumberToObject(root, "format", e.format);
    char hex[17];
    snprintf(hex, sizeof hex, "%016" PRIx64, hash);
    cJSON_AddStringToObject(root, "hash", hex);
    cJSON_AddNumberToObject(root, "level", level);
    cJSON_AddStringToObject(root, "data", data);
    cJSON *arr = cJSON_AddArrayToObject(root, "files");
    cu_status st = 0;
    uint64_t old_total = 0, new_total = 0;
    for (int i = 0; i < e.file_count && !st; i++) {
        char p[CU_CACHE_PATH_MAX + 256];
        fmt_ok(p, sizeof p, "%s/%s", dpath, e.files[i].name);
        uint64_t size = 0, sum = 0;
        if (!file_checksum(p, &size, &sum)) {
            cu_error_set(err, CU_EXIT_INPUT, "%s: missing, cannot adopt the entry", p);
            st = CU_EXIT_INPUT;
            break;
        }
        old_total += e.files[i].size;
        new_total += size;
        char ck[17];
        snprintf(ck, sizeof ck, "%016" PRIx64, sum);
        cJSON *f = cJSON_CreateObject();
        cJSON_AddStringToObject(f, "name", e.files[i].name);
        cJSON_AddNumberToObject(f, "size", (double)size);
        cJSON_AddStringToObject(f, "fnv1a64", ck);
        cJSON_AddItemToArray(arr, f);
    }
    cu_cache_entry_free(&e);
    char *text = st ? NULL : cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    if (!st) st = text ? cu_write_file_atomic(rpath, text, strlen(text), err) : CU_EXIT_IO;
    free(text);
    pthread_mutex_unlock(&g_commit_lock);
    pthread_mutex_lock(&c->lock);
    if (!st) c->st.bytes = c->st.bytes + new_total >= old_total ? c->st.bytes + new_total - old_total : 0;
    pthread_mutex_unlock(&c->lock);
    if (!st) {
        CU_INFO("CACHE", "%016" PRIx64 "_%d: edited files adopted", hash, level);
        touch_now(dpath);
    }
    return st;
}

unsigned cu_disk_cache_levels(cu_disk_cache *c, uint64_t hash) {
    unsigned m = 0;
    for (int l = 0; l < CU_CACHE_LEVELS; l++) {
        char rpath[CU_CACHE_PATH_MAX + 64];
        record_path(c, hash, l, rpath, sizeof rpath);
        if (cu_file_exists(rpath)) m |= 1u << l;
    }
    return m;
}

bool cu_disk_cache_remove(cu_disk_cache *c, uint64_t hash, int level) {
    if (level < 0 || level >= CU_CACHE_LEVELS) return false;
    char rpath[CU_CACHE_PATH_MAX + 64], data[128] = "";
    record_path(c, hash, level, rpath, sizeof rpath);
    cu_cache_entry e;
    uint64_t bytes = 0;
    int r = load_record(c, rpath, &e, data, sizeof data, NULL, NULL);
    if (r == 1) return false;
    if (r == 0) {
        for (int i = 0; i < e.file_count; i++) bytes += e.files[i].size;
        cu_cache_entry_free(&e);
    }
    /* Record first: once it is gone the entry is gone, whatever happens to the data. */
    unlink(rpath);
    remove_entry_files(c, rpath, r == 0 ? data : NULL);
    pthread_mutex_lock(&c->lock);
    c->st.bytes = c->st.bytes > bytes ? c->st.bytes - bytes : 0;
    if (c->st.entries > 0) c->st.entries--;
    pthread_mutex_unlock(&c->lock);
    return true;
}

/* ---- gc and clean -------------------------------------------------------------------------------- */

static int cmp_used(const void *a, const void *b) {
    const scan_item *x = a, *y = b;
    if (x->bad != y->bad) return x->bad ? -1 : 1; /* broken entries go first */
    if (x->used.tv_sec != y->used.tv_sec) return x->used.tv_sec < y->used.tv_sec ? -1 : 1;
    if (x->used.tv_nsec != y->used.tv_nsec) return x->used.tv_nsec < y->used.tv_nsec ? -1 : 1;
    return 0;
}

static uint64_t gc_locked(cu_disk_cache *c, uint64_t max_bytes, bool protect, uint64_t phash, int plevel) {
    scan_item *items;
    int n = scan_entries(c, &items);
    qsort(items, (size_t)n, sizeof *items, cmp_used);
    uint64_t total = 0, freed = 0;
    for (int i = 0; i < n; i++) total += items[i].bytes;
    int evicted = 0, left = n;
    for (int i = 0; i < n && (total > max_bytes || items[i].bad); i++) {
        if (protect && items[i].hash == phash && items[i].level == plevel) continue;
        if (!items[i].bad && left <= 1) break; /* keep the newest entry */
        char rpath[CU_CACHE_PATH_MAX + 64], data[128] = "";
        record_path(c, items[i].hash, items[i].level, rpath, sizeof rpath);
        cu_cache_entry e;
        int r = load_record(c, rpath, &e, data, sizeof data, NULL, NULL);
        if (r == 0) cu_cache_entry_free(&e);
        if (items[i].bad && total <= max_bytes && r == 0) {
            /* Looked broken during the scan; another process may have just replaced it. */
            char dpath[CU_CACHE_PATH_MAX + 256];
            struct stat sb;
            if (fmt_ok(dpath, sizeof dpath, "%s/%s", c->dir, data) && stat(dpath, &sb) == 0) continue;
        }
        unlink(rpath);
        remove_entry_files(c, rpath, r == 0 ? data : NULL);
        total -= items[i].bytes;
        freed += items[i].bytes;
        evicted++;
        left--;
        CU_EVENT(CU_EV_CACHE_EVICT, CU_EVF_HASH("hash", items[i].hash), CU_EVF_INT("level", items[i].level),
                 CU_EVF_INT("bytes", (int64_t)items[i].bytes));
    }
    free(items);
    pthread_mutex_lock(&c->lock);
    c->st.evictions += (uint64_t)evicted;
    c->st.evicted_bytes += freed;
    c->st.bytes = total;
    c->st.entries = left;
    pthread_mutex_unlock(&c->lock);
    return freed;
}

uint64_t cu_disk_cache_gc(cu_disk_cache *c, uint64_t max_bytes) {
    pthread_rwlock_wrlock(&g_put_lock);
    uint64_t f = gc_locked(c, max_bytes ? max_bytes : c->desc.max_bytes, false, 0, 0);
    pthread_rwlock_unlock(&g_put_lock);
    return f;
}

int cu_disk_cache_clean(cu_disk_cache *c) {
    /* Exclusive: no put of this process is in flight (any cache object), so our own pid's
     * leftovers are stale too. */
    pthread_rwlock_wrlock(&g_put_lock);
    DIR *dh = opendir(c->dir);
    int removed = 0;
    if (dh) {
        long self = (long)getpid();
        time_t now = time(NULL);
        struct dirent *de;
        while ((de = readdir(dh))) {
            const char *nm = de->d_name;
            if (!strcmp(nm, ".") || !strcmp(nm, "..")) continue;
            char p[CU_CACHE_PATH_MAX + 256];
            if (!fmt_ok(p, sizeof p, "%s/%s", c->dir, nm)) continue;
            struct stat sb;
            if (lstat(p, &sb) != 0) continue;
            bool old = now - sb.st_mtime > STALE_AGE_S;
            long pid = 0;
            uint64_t hash;
            int level;
            const char *t = strstr(nm, ".tmp.");
            if (t) {
                /* "<anything>.tmp.<pid>": a temporary of cu_write_file_atomic or of a writer. */
                char *end;
                pid = strtol(t + 5, &end, 10);
                if (*end != 0 || pid <= 0) continue;
                if (pid == self || !pid_alive(pid) || old) {
                    remove_tree(p);
                    removed++;
                }
            } else if (S_ISDIR(sb.st_mode) && parse_data_name(nm, &hash, &level, &pid)) {
                char rpath[CU_CACHE_PATH_MAX + 64], data[128] = "";
                record_path(c, hash, level, rpath, sizeof rpath);
                cu_cache_entry e;
                if (load_record(c, rpath, &e, data, sizeof data, NULL, NULL) == 0) cu_cache_entry_free(&e);
                if (!strcmp(data, nm)) continue; /* committed */
                if (pid == self || !pid_alive(pid) || old) {
                    remove_tree(p);
                    removed++;
                }
            }
        }
        closedir(dh);
    }
    pthread_rwlock_unlock(&g_put_lock);
    if (removed) {
        pthread_mutex_lock(&c->lock);
        c->st.stale_removed += (uint64_t)removed;
        pthread_mutex_unlock(&c->lock);
        CU_INFO("CACHE", "%s: removed %d stale temporaries", c->dir, removed);
    }
    return removed;
}
