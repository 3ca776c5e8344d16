/* pjson.h — a small JSON reader that remembers where every value is (playthrough scripts).
 *
 * Scripts must fail with "file:line:column: what" (SPEC §6, exit 2), and the scene loader's
 * position scanner is private to systems/scene, so the playthrough module parses its own files
 * with this strict recursive-descent reader (RFC 8259: no comments, no trailing commas, no NaN).
 * Every node keeps the byte offset of its value and, for object members, of its key; a `used`
 * flag lets the script validator report keys it did not understand. Depth is limited to
 * CU_PJ_MAX_DEPTH so hostile input cannot exhaust the stack. Duplicate keys are an error.
 */
#ifndef CU_PJSON_H
#define CU_PJSON_H

#include <stdbool.h>
#include <stddef.h>

#include "core/log.h"

#define CU_PJ_MAX_DEPTH 64

typedef enum cu_pj_kind { CU_PJ_NULL, CU_PJ_BOOL, CU_PJ_NUMBER, CU_PJ_STRING, CU_PJ_ARRAY, CU_PJ_OBJECT } cu_pj_kind;

typedef struct cu_pj {
    cu_pj_kind kind;
    size_t off;          /* first byte of the value */
    size_t end;          /* one past its last byte */
    size_t key_off;      /* opening quote of the member's key (objects' members), else = off */
    char *key;           /* member key (NULL for array elements and the root) */
    char *str;           /* CU_PJ_STRING (NUL-terminated, escapes decoded) */
    double num;          /* CU_PJ_NUMBER */
    bool boolean;        /* CU_PJ_BOOL */
    struct cu_pj *child; /* first element / member */
    struct cu_pj *next;  /* next sibling */
    int count;           /* elements / members */
    bool used;           /* set by readers that consumed this member */
} cu_pj;

/* A parsed document: the tree plus the text it came from (for positions). */
typedef struct cu_pj_doc {
    cu_pj *root;
    char *text;          /* owned copy */
    size_t len;
    char name[512];      /* used in messages */
} cu_pj_doc;

/* Parse; on failure returns CU_EXIT_INPUT with err = "name:line:col: what". Release with
 * cu_pj_doc_free (also after a failure). */
cu_status cu_pj_parse(cu_pj_doc *doc, const char *text, size_t len, const char *name, cu_error *err);
void cu_pj_doc_free(cu_pj_doc *doc);

/* Member lookup (marks it used); NULL if absent or node is not an object. */
cu_pj *cu_pj_get(cu_pj *obj, const char *key);
/* "name:line:col" of a node's value (at_key: of its key when it has one). */
void cu_pj_where(const cu_pj_doc *doc, const cu_pj *node, bool at_key, char *buf, size_t cap);
/* Fill err with "name:line:col: <fmt>" at node and return CU_EXIT_INPUT. */
cu_status cu_pj_fail(const cu_pj_doc *doc, const cu_pj *node, cu_error *err, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
const char *cu_pj_kind_name(cu_pj_kind k);

#endif
