/* doc.h — JSON documents that remember where every value is, and structs loaded from them.
 *
 * Every JSON file the project reads (scenes, playthrough scripts, editor input scripts, bake
 * manifests) is read through this module, so all of them report errors the same way: "FILE:LINE:COL: what", LINE and COL counted from 1, COL in
 * bytes. It knows JSON and the reflection tables of ecs/reflect.h, nothing of what the documents
 * describe: what a kind of document adds (inheritance between its structs, rules across fields)
 * comes in through a cu_doc_hooks given by its owner.
 *
 * Reading (doc_json.c): cJSON parses (it keeps no positions), then a scanner records the offset of
 * every value and key in document order and the two are paired into a tree of cu_doc_node. Before
 * cJSON runs, a bracket counter refuses nesting deeper than the caller's limit (cJSON recurses).
 * Parse failures come back as a cu_doc_problem (what and where), worded by the caller, so a kind
 * of document keeps the messages its users and tests know.
 *
 * Reflection (doc_reflect.c): cu_doc_load fills a struct described by a cu_type from an object
 * node: every key is looked up, type- and range-checked and stored; unknown keys are warnings,
 * duplicate keys and missing required keys errors, and messages end with the key path
 * ("clouds[2].radii"). cu_doc_to_json writes a struct back with keys in table order and numbers in
 * their shortest round-tripping form, so load → save is a fixed point. cu_doc_print_schema prints
 * a table set as Markdown.
 */
#ifndef CU_DOC_H
#define CU_DOC_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "core/log.h"
#include "ecs/reflect.h"

/* ---- Documents ---------------------------------------------------------------------------- */

typedef enum cu_doc_kind {
    CU_DOC_NULL,
    CU_DOC_BOOL,
    CU_DOC_NUMBER,
    CU_DOC_STRING,
    CU_DOC_ARRAY,
    CU_DOC_OBJECT,
} cu_doc_kind;

typedef struct cu_doc_node {
    cu_doc_kind kind;
    size_t off;               /* first byte of the value */
    size_t end;               /* one past its last byte */
    size_t key_off;           /* opening quote of the member's key (object members), else = off */
    const char *key;          /* member key (NULL for array elements and the root) */
    const char *str;          /* CU_DOC_STRING (NUL-terminated, escapes decoded) */
    double num;               /* CU_DOC_NUMBER */
    bool boolean;             /* CU_DOC_BOOL */
    struct cu_doc_node *child; /* first element / member */
    struct cu_doc_node *next;  /* next sibling */
    int count;                /* elements / members */
    bool used;                /* set by cu_doc_get: readers report the members they did not use */
} cu_doc_node;

/* A parsed document: the tree and the text it came from (for positions). */
typedef struct cu_doc {
    cu_doc_node *root;
    char *text;               /* owned, NUL-terminated copy */
    size_t len;
    char *name;               /* used in messages */
    cu_doc_node *nodes;       /* every node, in document order */
    size_t node_count;
    void *parsed;             /* the parser's tree (owns the strings) */
} cu_doc;

typedef enum cu_doc_problem_kind {
    CU_DOC_FINE = 0,
    CU_DOC_TOO_DEEP,          /* off: the first bracket past max_depth */
    CU_DOC_SYNTAX,            /* off: where the parser stopped (at most len - 1 for text that is not empty) */
    CU_DOC_TRAILING,          /* off: the first byte after the value that is not white space */
    CU_DOC_NO_MEMORY,
} cu_doc_problem_kind;

typedef struct cu_doc_problem {
    cu_doc_problem_kind kind;
    size_t off;
    bool truncated;           /* CU_DOC_SYNTAX: the text ends inside a string, array or object */
    bool wants_key;           /* CU_DOC_SYNTAX: off is where an object needs a "key" (after '{' or ',') */
} cu_doc_problem;

/* Parse text[len] (need not end in NUL; a UTF-8 byte order mark is skipped). Returns 0, or
 * CU_EXIT_INPUT (CU_EXIT_IO when out of memory) with *problem saying what and where. Duplicate
 * keys are kept (see cu_doc_duplicate_key). Release with cu_doc_free, also after a failure. */
cu_status cu_doc_parse(cu_doc *doc, const char *text, size_t len, const char *name, int max_depth,
                       cu_doc_problem *problem);
void cu_doc_free(cu_doc *doc);

/* Member lookup (the first with that key; marks it used); NULL if absent or obj is no object. */
cu_doc_node *cu_doc_get(cu_doc_node *obj, const char *key);
/* Lookup without marking. */
const cu_doc_node *cu_doc_find(const cu_doc_node *obj, const char *key);
/* Element i of an array (NULL when out of range or no array). */
const cu_doc_node *cu_doc_element(const cu_doc_node *arr, int i);
/* A key given twice in obj: the second occurrence that comes first in the text; NULL if none. */
const cu_doc_node *cu_doc_duplicate_key(const cu_doc_node *obj);
/* The same over the whole tree below node (itself included). */
const cu_doc_node *cu_doc_first_duplicate_key(const cu_doc_node *node);
/* "an object", "a number", ... */
const char *cu_doc_kind_name(cu_doc_kind k);

/* Positions. */
void cu_doc_line_col(const char *text, size_t len, size_t off, int *line, int *col);
/* "name:line:col" of text offset off / of a node's value (at_key: of its key when it has one;
 * node NULL: 1:1). */
void cu_doc_where_off(const cu_doc *doc, size_t off, char *buf, size_t cap);
void cu_doc_where(const cu_doc *doc, const cu_doc_node *node, bool at_key, char *buf, size_t cap);
/* Fill err with "name:line:col: <fmt>" at node and return CU_EXIT_INPUT. */
cu_status cu_doc_fail(const cu_doc *doc, const cu_doc_node *node, cu_error *err, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
/* Offset of the first bracket nested deeper than max_depth, or SIZE_MAX (strings skipped). */
size_t cu_doc_depth_check(const char *text, size_t len, int max_depth);

/* Shortest decimal form that reads back as the same double / float; integers below 2^53 (2^24)
 * print without exponent ("8000", not "8e+03"). */
void cu_doc_format_double(char *buf, size_t cap, double v);
void cu_doc_format_float(char *buf, size_t cap, float v);

/* ---- Structs from documents ---------------------------------------------------------------- */

struct cu_doc_loader;

/* A struct being validated and the object node it came from (for positions in messages). */
typedef struct cu_doc_check {
    struct cu_doc_loader *loader;
    const cu_doc_node *node;
} cu_doc_check;

/* What the owner of a kind of document adds to the generic walk. Every hook may be NULL. */
typedef struct cu_doc_hooks {
    void *user;
    /* The starting values of an array element (NULL: the table defaults). */
    void (*element_defaults)(void *user, const cu_type *t, void *el);
    /* Called before field f of obj is read (a field that starts from one read before it). */
    void (*before_field)(void *user, const cu_type *t, void *obj, const cu_field *f);
    /* Called after obj (of type t) was read without error: the rules a field's range cannot say.
     * Report with cu_doc_check_fail. */
    void (*validate)(void *user, const cu_doc_check *c, const cu_type *t, void *obj);
    /* Saving: the struct sub-struct field f of obj is diffed against (only the keys that differ
     * are written), or NULL to write it whole. */
    const void *(*field_base)(void *user, const cu_type *t, const void *obj, const cu_field *f);
    /* Log tag of the unknown-key warnings ("SCENE"). */
    const char *warn_tag;
} cu_doc_hooks;

/* Load obj (of type t, already holding its starting values) from node. On failure returns
 * CU_EXIT_INPUT (CU_EXIT_IO when out of memory) with err "name:line:col: what (key.path)"; obj may
 * then hold arrays to release with cu_reflect_free. key_path names node in messages ("" = the top
 * level). */
cu_status cu_doc_load(const cu_doc *doc, const cu_doc_node *node, const char *key_path, const cu_type *t, void *obj,
                      const cu_doc_hooks *hooks, cu_error *err);
/* Child of the checked object (NULL if absent). */
const cu_doc_node *cu_doc_check_child(const cu_doc_check *c, const char *key);
/* Fail at node (NULL: the checked object itself); key, when not NULL, is appended to the key path. */
void cu_doc_check_fail(const cu_doc_check *c, const cu_doc_node *node, const char *key, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
/* Fail at node with the message "what (key_path)" ("top level" for ""), as cu_doc_load words it. */
cu_status cu_doc_fail_path(const cu_doc *doc, const cu_doc_node *node, const char *key_path, cu_error *err,
                           const char *fmt, ...) __attribute__((format(printf, 5, 6)));

/* Canonical JSON of obj (malloc'd, caller frees; NULL when out of memory), ending in a newline. */
char *cu_doc_to_json(const cu_type *t, const void *obj, const cu_doc_hooks *hooks);

/* Every key of t and the types below it as Markdown tables (a type shown once is not repeated). */
void cu_doc_print_schema(FILE *out, const cu_type *t, const char *top_label);

#endif
