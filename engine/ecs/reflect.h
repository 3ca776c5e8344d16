/* reflect.h — field reflection: each field of a component or scene struct is declared once.
 *
 * A cu_type lists its fields (name, type, offset, count, default, min, max, units). Scene JSON
 * load/save (engine/doc) and the editor's property panels walk these tables, so adding a field
 * to a struct and its table is all that is needed for it to be loaded, saved, validated and shown.
 *
 * Conventions:
 * - CU_F_F64/F32/I32/U32/U64/BOOL: `count` scalars at `offset` (count 1 = scalar, 3 = vec3...).
 * - CU_F_STR: a char[count] buffer at `offset` (NUL-terminated, count includes the NUL).
 * - CU_F_ENUM: an int at `offset`, named by `enums` (terminated by a {NULL, 0} item).
 * - CU_F_STRUCT: a nested struct of type `sub` at `offset` (`count` of them in a row).
 * - CU_F_ARRAY: a dynamic array: a `void *` at `offset` pointing to elements of type `sub`, and
 *   an int count at `count_offset`. Elements are malloc'd by the loader; cu_reflect_free frees.
 * - `present_offset`: when nonzero + flag CU_FIELD_PRESENCE, a bool at that offset is set when
 *   the key appeared in the file (optional sections such as "terrain", per-cloud "bake").
 * - def/min/max apply to every scalar of a numeric field; min > max means "no range check".
 */
#ifndef CU_REFLECT_H
#define CU_REFLECT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum cu_ftype {
    CU_F_BOOL,
    CU_F_I32,
    CU_F_U32,
    CU_F_U64,
    CU_F_F32,
    CU_F_F64,
    CU_F_STR,
    CU_F_ENUM,
    CU_F_STRUCT,
    CU_F_ARRAY,
} cu_ftype;

enum {
    CU_FIELD_REQUIRED = 1u << 0, /* missing key is an error */
    CU_FIELD_PRESENCE = 1u << 1, /* present_offset holds a bool "appeared in the file" */
    CU_FIELD_NOSAVE = 1u << 2,   /* run-time state, never saved */
    CU_FIELD_UNIT = 1u << 3,     /* a vec3 normalised on load (directions) */
    CU_FIELD_HIDDEN = 1u << 4,   /* not shown in editor panels */
    CU_FIELD_SKIP_DEFAULT = 1u << 5, /* saved only when it differs from its default (options beyond
                                        docs/contract.md §7: files that do not use them keep their old text) */
    CU_FIELD_INLINE = 1u << 6,   /* a nested object of scalars that stays on its parent's line when saved
                                    (the parent is still written on one line if it is otherwise a leaf) */
};

typedef struct cu_enum_item {
    const char *name;
    int value;
} cu_enum_item;

struct cu_type;

typedef struct cu_field {
    const char *name;
    cu_ftype type;
    size_t offset;
    int count;
    double def, min, max;
    const char *units;
    const char *doc;
    uint32_t flags;
    const struct cu_type *sub;    /* CU_F_STRUCT, CU_F_ARRAY */
    const cu_enum_item *enums;    /* CU_F_ENUM */
    size_t count_offset;          /* CU_F_ARRAY: offset of the int element count */
    size_t present_offset;        /* CU_FIELD_PRESENCE */
    int max_count;                /* CU_F_ARRAY: largest accepted element count (0 = no limit) */
} cu_field;

typedef struct cu_type {
    const char *name;
    size_t size;
    const cu_field *fields;
    int field_count;
} cu_type;

/* Fill every field of `obj` (of type t) with its default (recursively; arrays become empty). */
void cu_reflect_defaults(const cu_type *t, void *obj);
/* Free the dynamic arrays inside `obj` (recursively); obj itself is not freed. */
void cu_reflect_free(const cu_type *t, void *obj);
/* Deep copy src into dst (dst is overwritten, not freed first). Returns false on OOM. */
bool cu_reflect_copy(const cu_type *t, void *dst, const void *src);
/* Deep equality. */
bool cu_reflect_equal(const cu_type *t, const void *a, const void *b);
/* Find a field by name; NULL if absent. */
const cu_field *cu_reflect_field(const cu_type *t, const char *name);
/* Resolve a dotted path ("area.min", "bake.views") from type t. obj may be NULL (the field alone);
 * else *holder (when holder is not NULL) is the object holding the field. section, when not NULL,
 * gets the first optional section (CU_FIELD_PRESENCE with a presence flag) the path went through,
 * or NULL, and *section_obj the object holding that section. NULL for an unknown name, a step
 * through a field that is no struct, or a path of 256 characters or more. */
const cu_field *cu_reflect_path(const cu_type *t, void *obj, const char *path, void **holder,
                                const cu_field **section, void **section_obj);
/* Name of an enum value (NULL if none), value of an enum name (-1 if none). */
const char *cu_reflect_enum_name(const cu_enum_item *items, int value);
int cu_reflect_enum_value(const cu_enum_item *items, const char *name);

/* Added by the ECS module (additive): generic access used by scene I/O, the ECS and the editor. */
/* Bytes of one scalar of `type` (0 for STR, STRUCT, ARRAY). */
size_t cu_reflect_scalar_size(cu_ftype type);
/* Address of field f inside obj. */
void *cu_reflect_ptr(const cu_field *f, void *obj);
/* Read / write scalar i (0 <= i < count) of a numeric, bool or enum field as a double;
 * false for other types or an index out of range. Writing does not range-check. */
bool cu_reflect_get_number(const cu_field *f, const void *obj, int i, double *out);
bool cu_reflect_set_number(const cu_field *f, void *obj, int i, double v);
/* Whether v lies in [min, max] (always true when min > max). */
bool cu_reflect_in_range(const cu_field *f, double v);
/* Resize a CU_F_ARRAY field to n elements: new ones get defaults, dropped ones are freed.
 * Returns false on OOM (the array keeps its old elements) or for a non-array field. */
bool cu_reflect_array_resize(const cu_field *f, void *obj, int n);
/* cu_reflect_equal ignoring fields whose flags intersect skip_flags (e.g. CU_FIELD_NOSAVE).
 * Presence bools are never compared. */
bool cu_reflect_equal_except(const cu_type *t, const void *a, const void *b, uint32_t skip_flags);

/* Table declaration helpers, one line per key (designated initialisers: unspecified members are
 * zero). T is the struct, key the JSON name, m the member; fl are CU_FIELD_* flags, text the
 * one-line doc. Numbers: ft a numeric or bool cu_ftype, n scalars, default d, range [lo, hi]
 * (lo > hi: none), units u. CU_TYPE defines `const cu_type var` over a static table. */
#define CU_FIELD_NUM(T, key, ft, m, n, d, lo, hi, u, fl, text) \
    {.name = key, .type = ft, .offset = offsetof(T, m), .count = (n), .def = (d), .min = (lo), \
     .max = (hi), .units = (u), .doc = (text), .flags = (fl)}
#define CU_FIELD_STR(T, key, m, n, fl, text) \
    {.name = key, .type = CU_F_STR, .offset = offsetof(T, m), .count = (n), .min = 1, .max = 0, \
     .doc = (text), .flags = (fl)}
#define CU_FIELD_ENUM(T, key, m, items, d, fl, text) \
    {.name = key, .type = CU_F_ENUM, .offset = offsetof(T, m), .count = 1, .def = (d), .min = 1, \
     .max = 0, .doc = (text), .flags = (fl), .enums = (items)}
#define CU_FIELD_SUB(T, key, m, st, fl, pres, text) \
    {.name = key, .type = CU_F_STRUCT, .offset = offsetof(T, m), .count = 1, .min = 1, .max = 0, \
     .doc = (text), .flags = (fl), .sub = &(st), .present_offset = (pres)}
/* n structs of type st in a row (T's member m is an array of n of them; no presence bool). */
#define CU_FIELD_SUBS(T, key, m, n, st, fl, text) \
    {.name = key, .type = CU_F_STRUCT, .offset = offsetof(T, m), .count = (n), .min = 1, .max = 0, \
     .doc = (text), .flags = (fl), .sub = &(st)}
#define CU_FIELD_ARRAY(T, key, m, cnt, st, maxn, fl, text) \
    {.name = key, .type = CU_F_ARRAY, .offset = offsetof(T, m), .count = 1, .min = 1, .max = 0, \
     .doc = (text), .flags = (fl), .sub = &(st), .count_offset = offsetof(T, cnt), .max_count = (maxn)}
#define CU_TYPE(var, T, label, table) \
    const cu_type var = {.name = label, .size = sizeof(T), .fields = table, \
                         .field_count = (int)(sizeof table / sizeof table[0])}

#endif
