/* reflect.c — walking field tables (reflect.h): defaults, deep free/copy/equality, lookups.
 *
 * Every consumer of a reflected struct (scene load/save, the ECS's generic component access, the
 * editor's panels) goes through these few walkers, so the rules of reflect.h (what a count means
 * for each type, how dynamic arrays own their elements) live in exactly one place. Not a paper
 * section: this is engine plumbing (docs/ecs.md "Components and reflection").
 *
 * Ownership: the only memory a reflected object owns is the element block of each CU_F_ARRAY
 * field (recursively). cu_reflect_free releases it; cu_reflect_copy duplicates it.
 */
#include "ecs/reflect.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Scalars of a fixed-size type; 0 for the composite ones. */
size_t cu_reflect_scalar_size(cu_ftype type) {
    switch (type) {
    case CU_F_BOOL: return sizeof(bool);
    case CU_F_I32: return sizeof(int32_t);
    case CU_F_U32: return sizeof(uint32_t);
    case CU_F_U64: return sizeof(uint64_t);
    case CU_F_F32: return sizeof(float);
    case CU_F_F64: return sizeof(double);
    case CU_F_ENUM: return sizeof(int);
    default: return 0;
    }
}

/* A count of 0 in a table written by hand means "one": every field holds at least one value. */
static int field_count(const cu_field *f) { return f->count > 0 ? f->count : 1; }

void *cu_reflect_ptr(const cu_field *f, void *obj) { return (char *)obj + f->offset; }

/* Element count of a dynamic array; a negative count (corrupt object) reads as empty so walkers
 * never index outside the block. */
static int array_len(const cu_field *f, const void *obj) {
    int n;
    memcpy(&n, (const char *)obj + f->count_offset, sizeof n);
    return n > 0 ? n : 0;
}

static void *array_data(const cu_field *f, const void *obj) {
    void *p;
    memcpy(&p, (const char *)obj + f->offset, sizeof p);
    return p;
}

static void array_store(const cu_field *f, void *obj, void *data, int n) {
    memcpy((char *)obj + f->offset, &data, sizeof data);
    memcpy((char *)obj + f->count_offset, &n, sizeof n);
}

bool cu_reflect_set_number(const cu_field *f, void *obj, int i, double v) {
    if (i < 0 || i >= field_count(f)) return false;
    char *p = (char *)obj + f->offset;
    switch (f->type) {
    case CU_F_BOOL: ((bool *)p)[i] = v != 0.0; return true;
    case CU_F_I32: ((int32_t *)p)[i] = (int32_t)v; return true;
    case CU_F_U32: ((uint32_t *)p)[i] = v > 0.0 ? (uint32_t)v : 0u; return true;
    case CU_F_U64: ((uint64_t *)p)[i] = v > 0.0 ? (uint64_t)v : 0u; return true;
    case CU_F_F32: ((float *)p)[i] = (float)v; return true;
    case CU_F_F64: ((double *)p)[i] = v; return true;
    case CU_F_ENUM: ((int *)p)[i] = (int)v; return true;
    default: return false;
    }
}

bool cu_reflect_get_number(const cu_field *f, const void *obj, int i, double *out) {
    if (i < 0 || i >= field_count(f)) return false;
    const char *p = (const char *)obj + f->offset;
    switch (f->type) {
    case CU_F_BOOL: *out = ((const bool *)p)[i] ? 1.0 : 0.0; return true;
    case CU_F_I32: *out = ((const int32_t *)p)[i]; return true;
    case CU_F_U32: *out = ((const uint32_t *)p)[i]; return true;
    case CU_F_U64: *out = (double)((const uint64_t *)p)[i]; return true;
    case CU_F_F32: *out = ((const float *)p)[i]; return true;
    case CU_F_F64: *out = ((const double *)p)[i]; return true;
    case CU_F_ENUM: *out = ((const int *)p)[i]; return true;
    default: return false;
    }
}

bool cu_reflect_in_range(const cu_field *f, double v) {
    if (f->min > f->max) return true;
    return v >= f->min && v <= f->max;
}

void cu_reflect_defaults(const cu_type *t, void *obj) {
    /* Zero first so members the table does not list (run-time state) start from a known value. */
    if (t->size) memset(obj, 0, t->size);
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        char *p = (char *)obj + f->offset;
        switch (f->type) {
        case CU_F_STR:
            if (f->count > 0) memset(p, 0, (size_t)f->count);
            break;
        case CU_F_STRUCT:
            if (f->sub)
                for (int i = 0; i < field_count(f); i++) cu_reflect_defaults(f->sub, p + (size_t)i * f->sub->size);
            break;
        case CU_F_ARRAY:
            array_store(f, obj, NULL, 0);
            break;
        default:
            for (int i = 0; i < field_count(f); i++) cu_reflect_set_number(f, obj, i, f->def);
            break;
        }
        if ((f->flags & CU_FIELD_PRESENCE) && f->present_offset) {
            bool no = false;
            memcpy((char *)obj + f->present_offset, &no, sizeof no);
        }
    }
}

void cu_reflect_free(const cu_type *t, void *obj) {
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        char *p = (char *)obj + f->offset;
        if (f->type == CU_F_STRUCT && f->sub) {
            for (int i = 0; i < field_count(f); i++) cu_reflect_free(f->sub, p + (size_t)i * f->sub->size);
        } else if (f->type == CU_F_ARRAY) {
            char *data = array_data(f, obj);
            int n = array_len(f, obj);
            if (data && f->sub)
                for (int i = 0; i < n; i++) cu_reflect_free(f->sub, data + (size_t)i * f->sub->size);
            free(data);
            array_store(f, obj, NULL, 0);
        }
    }
}

bool cu_reflect_array_resize(const cu_field *f, void *obj, int n) {
    if (f->type != CU_F_ARRAY || !f->sub || n < 0) return false;
    char *data = array_data(f, obj);
    int old = array_len(f, obj);
    size_t es = f->sub->size;
    for (int i = n; i < old; i++) cu_reflect_free(f->sub, data + (size_t)i * es);
    if (n == 0) {
        free(data);
        array_store(f, obj, NULL, 0);
        return true;
    }
    char *nd = realloc(data, (size_t)n * es);
    if (!nd) {
        /* Keep what was there (shrunk elements were freed above: record the smaller count). */
        array_store(f, obj, data, old < n ? old : n);
        return false;
    }
    for (int i = old; i < n; i++) cu_reflect_defaults(f->sub, nd + (size_t)i * es);
    array_store(f, obj, nd, n);
    return true;
}

/* After a flat memcpy, dst's arrays still point at src's blocks: give dst its own. Once an
 * allocation fails, the remaining arrays are emptied (never left shared) so dst stays freeable. */
static bool deep_fix(const cu_type *t, void *dst, const void *src, bool ok) {
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->type == CU_F_STRUCT && f->sub) {
            for (int i = 0; i < field_count(f); i++) {
                size_t o = f->offset + (size_t)i * f->sub->size;
                ok = deep_fix(f->sub, (char *)dst + o, (const char *)src + o, ok);
            }
        } else if (f->type == CU_F_ARRAY) {
            const char *sdata = array_data(f, src);
            int n = array_len(f, src);
            if (!ok || !sdata || n == 0 || !f->sub) {
                array_store(f, dst, NULL, 0);
                continue;
            }
            size_t es = f->sub->size;
            char *d = malloc((size_t)n * es);
            if (!d) {
                array_store(f, dst, NULL, 0);
                ok = false;
                continue;
            }
            memcpy(d, sdata, (size_t)n * es);
            array_store(f, dst, d, n);
            for (int i = 0; i < n; i++)
                ok = deep_fix(f->sub, d + (size_t)i * es, sdata + (size_t)i * es, ok);
        }
    }
    return ok;
}

bool cu_reflect_copy(const cu_type *t, void *dst, const void *src) {
    if (dst == src) return true;
    if (t->size) {
        memcpy(dst, src, t->size);
    } else {
        /* No size: copy the listed fields only. */
        for (int k = 0; k < t->field_count; k++) {
            const cu_field *f = &t->fields[k];
            size_t n;
            switch (f->type) {
            case CU_F_STR: n = (size_t)(f->count > 0 ? f->count : 0); break;
            case CU_F_STRUCT: n = f->sub ? f->sub->size * (size_t)field_count(f) : 0; break;
            case CU_F_ARRAY:
                memcpy((char *)dst + f->offset, (const char *)src + f->offset, sizeof(void *));
                memcpy((char *)dst + f->count_offset, (const char *)src + f->count_offset, sizeof(int));
                n = 0;
                break;
            default: n = cu_reflect_scalar_size(f->type) * (size_t)field_count(f); break;
            }
            if (n) memcpy((char *)dst + f->offset, (const char *)src + f->offset, n);
        }
    }
    bool ok = deep_fix(t, dst, src, true);
    if (!ok) cu_reflect_free(t, dst);
    return ok;
}

/* NaN equals NaN here: equality is "same content", which is what round-trip tests ask. */
static bool num_equal(double a, double b) { return a == b || (isnan(a) && isnan(b)); }

bool cu_reflect_equal_except(const cu_type *t, const void *a, const void *b, uint32_t skip_flags) {
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->flags & skip_flags) continue;
        const char *pa = (const char *)a + f->offset, *pb = (const char *)b + f->offset;
        switch (f->type) {
        case CU_F_STR:
            if (f->count > 0 && strncmp(pa, pb, (size_t)f->count) != 0) return false;
            break;
        case CU_F_STRUCT:
            if (!f->sub) break;
            for (int i = 0; i < field_count(f); i++) {
                size_t o = (size_t)i * f->sub->size;
                if (!cu_reflect_equal_except(f->sub, pa + o, pb + o, skip_flags)) return false;
            }
            break;
        case CU_F_ARRAY: {
            int na = array_len(f, a), nb = array_len(f, b);
            if (na != nb) return false;
            const char *da = array_data(f, a), *db = array_data(f, b);
            if (na == 0 || da == db) break;
            if (!da || !db || !f->sub) return false;
            for (int i = 0; i < na; i++) {
                size_t o = (size_t)i * f->sub->size;
                if (!cu_reflect_equal_except(f->sub, da + o, db + o, skip_flags)) return false;
            }
            break;
        }
        case CU_F_U64:
            /* Compared as integers: doubles lose bits past 2^53. */
            for (int i = 0; i < field_count(f); i++)
                if (((const uint64_t *)pa)[i] != ((const uint64_t *)pb)[i]) return false;
            break;
        default:
            for (int i = 0; i < field_count(f); i++) {
                double va = 0, vb = 0;
                cu_reflect_get_number(f, a, i, &va);
                cu_reflect_get_number(f, b, i, &vb);
                if (!num_equal(va, vb)) return false;
            }
            break;
        }
    }
    return true;
}

bool cu_reflect_equal(const cu_type *t, const void *a, const void *b) { return cu_reflect_equal_except(t, a, b, 0); }

const cu_field *cu_reflect_field(const cu_type *t, const char *name) {
    if (!t || !name) return NULL;
    for (int k = 0; k < t->field_count; k++)
        if (t->fields[k].name && strcmp(t->fields[k].name, name) == 0) return &t->fields[k];
    return NULL;
}

const cu_field *cu_reflect_path(const cu_type *t, void *obj, const char *path, void **holder,
                                const cu_field **section, void **section_obj) {
    char buf[256];
    if (!t || !path || strlen(path) >= sizeof buf) return NULL;
    memcpy(buf, path, strlen(path) + 1);
    if (section) *section = NULL;
    for (char *p = buf;;) {
        char *dot = strchr(p, '.');
        if (dot) *dot = 0;
        const cu_field *f = cu_reflect_field(t, p);
        if (!f) return NULL;
        if (!dot) {
            if (holder) *holder = obj;
            return f;
        }
        if (f->type != CU_F_STRUCT) return NULL;
        if (section && !*section && (f->flags & CU_FIELD_PRESENCE) && f->present_offset) {
            *section = f;
            if (section_obj) *section_obj = obj;
        }
        if (obj) obj = cu_reflect_ptr(f, obj);
        t = f->sub;
        p = dot + 1;
    }
}

const char *cu_reflect_enum_name(const cu_enum_item *items, int value) {
    if (!items) return NULL;
    for (; items->name; items++)
        if (items->value == value) return items->name;
    return NULL;
}

int cu_reflect_enum_value(const cu_enum_item *items, const char *name) {
    if (!items || !name) return -1;
    for (; items->name; items++)
        if (strcmp(items->name, name) == 0) return items->value;
    return -1;
}
