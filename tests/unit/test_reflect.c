/* test_reflect.c — field reflection walkers (engine/ecs/reflect.c) on small types of their own:
 * defaults (nested structs, arrays become empty, presence flags cleared), deep copy that owns its
 * arrays, deep equality that sees a change anywhere, lookups of fields and enum names. */
#include "tests/test.h"

#include <stdlib.h>
#include <string.h>

#include "ecs/reflect.h"

typedef struct leaf {
    float w;
    int32_t k;
} leaf;

static const cu_field leaf_fields[] = {
    CU_FIELD_NUM(leaf, "w", CU_F_F32, w, 1, 0.25, 0, 1, NULL, 0, NULL),
    CU_FIELD_NUM(leaf, "k", CU_F_I32, k, 1, -7, 1, 0, NULL, 0, NULL),
};
static CU_TYPE(leaf_type, leaf, "leaf", leaf_fields);

typedef struct node {
    double pos[3];
    leaf leaves_fixed[2];
    leaf *kids;
    int nkids;
} node;

static const cu_field node_fields[] = {
    CU_FIELD_NUM(node, "pos", CU_F_F64, pos, 3, 1.5, -10, 10, "m", 0, NULL),
    CU_FIELD_SUBS(node, "leaves_fixed", leaves_fixed, 2, leaf_type, 0, NULL),
    CU_FIELD_ARRAY(node, "kids", kids, nkids, leaf_type, 100, 0, NULL),
};
static CU_TYPE(node_type, node, "node", node_fields);

static const cu_enum_item colour_items[] = {{"red", 0}, {"green", 1}, {"blue", 5}, {NULL, 0}};

typedef struct root {
    bool on;
    uint32_t seed;
    uint64_t big;
    char name[16];
    int colour;
    node main;
    bool main_present;
    node *nodes;
    int nnodes;
    int runtime; /* NOSAVE */
} root;

static const cu_field root_fields[] = {
    CU_FIELD_NUM(root, "on", CU_F_BOOL, on, 1, 1, 0, 0, NULL, 0, NULL),
    CU_FIELD_NUM(root, "seed", CU_F_U32, seed, 1, 42, 1, 1000, NULL, 0, NULL),
    CU_FIELD_NUM(root, "big", CU_F_U64, big, 1, 9, 0, 0, NULL, 0, NULL),
    CU_FIELD_STR(root, "name", name, 16, 0, NULL),
    CU_FIELD_ENUM(root, "colour", colour, colour_items, 5, 0, NULL),
    CU_FIELD_SUB(root, "main", main, node_type, CU_FIELD_PRESENCE, offsetof(root, main_present), NULL),
    CU_FIELD_ARRAY(root, "nodes", nodes, nnodes, node_type, 0, 0, NULL),
    CU_FIELD_NUM(root, "runtime", CU_F_I32, runtime, 1, 3, 0, 0, NULL, CU_FIELD_NOSAVE, NULL),
};
static CU_TYPE(root_type, root, "root", root_fields);

/* A root with two nodes, the second with three kids: exercises arrays inside arrays. */
static void make_filled(root *r) {
    cu_reflect_defaults(&root_type, r);
    strcpy(r->name, "cloud");
    r->main_present = true;
    const cu_field *fn = cu_reflect_field(&root_type, "nodes");
    CHECK(cu_reflect_array_resize(fn, r, 2));
    const cu_field *fk = cu_reflect_field(&node_type, "kids");
    CHECK(cu_reflect_array_resize(fk, &r->nodes[1], 3));
    r->nodes[1].kids[2].w = 0.75f;
    r->nodes[0].pos[2] = -4.0;
}

TEST(reflect, defaults_fill_every_level) {
    root r;
    memset(&r, 0xAB, sizeof r); /* garbage: defaults must overwrite it all */
    cu_reflect_defaults(&root_type, &r);
    CHECK(r.on);
    CHECK_EQ_INT(r.seed, 42);
    CHECK_EQ_INT(r.big, 9);
    CHECK_STR(r.name, "");
    CHECK_EQ_INT(r.colour, 5);
    CHECK(!r.main_present);
    for (int i = 0; i < 3; i++) CHECK_NEAR(r.main.pos[i], 1.5, 0);
    CHECK_NEAR(r.main.leaves_fixed[1].w, 0.25, 0);
    CHECK_EQ_INT(r.main.leaves_fixed[1].k, -7);
    CHECK(r.main.kids == NULL);
    CHECK_EQ_INT(r.main.nkids, 0);
    CHECK(r.nodes == NULL);
    CHECK_EQ_INT(r.nnodes, 0);
    CHECK_EQ_INT(r.runtime, 3);
    cu_reflect_free(&root_type, &r);
}

TEST(reflect, array_resize_gives_defaults_and_free_empties) {
    root r;
    make_filled(&r);
    CHECK_EQ_INT(r.nnodes, 2);
    CHECK_EQ_INT(r.nodes[1].nkids, 3);
    CHECK_NEAR(r.nodes[1].kids[0].w, 0.25, 0);
    CHECK_NEAR(r.nodes[0].pos[0], 1.5, 0);
    /* Shrinking frees the dropped node's kids (ASan would report a leak otherwise). */
    CHECK(cu_reflect_array_resize(cu_reflect_field(&root_type, "nodes"), &r, 1));
    CHECK_EQ_INT(r.nnodes, 1);
    CHECK(!cu_reflect_array_resize(cu_reflect_field(&root_type, "seed"), &r, 1));
    cu_reflect_free(&root_type, &r);
    CHECK(r.nodes == NULL);
    CHECK_EQ_INT(r.nnodes, 0);
    cu_reflect_free(&root_type, &r); /* twice is harmless */
}

TEST(reflect, copy_is_deep_and_equal) {
    root a, b;
    make_filled(&a);
    memset(&b, 0, sizeof b);
    CHECK(cu_reflect_copy(&root_type, &b, &a));
    CHECK(cu_reflect_equal(&root_type, &a, &b));
    CHECK(b.nodes != a.nodes);
    CHECK(b.nodes[1].kids != a.nodes[1].kids);
    CHECK_NEAR(b.nodes[1].kids[2].w, 0.75, 0);
    /* Changing the copy leaves the source alone. */
    b.nodes[1].kids[2].w = 0.5f;
    CHECK_NEAR(a.nodes[1].kids[2].w, 0.75, 0);
    CHECK(!cu_reflect_equal(&root_type, &a, &b));
    cu_reflect_free(&root_type, &a);
    cu_reflect_free(&root_type, &b);
}

/* Every field, at every depth, must be seen by equality. */
TEST(reflect, equal_sees_each_change) {
    root a, b;
    make_filled(&a);
    for (int which = 0; which < 11; which++) {
        CHECK(cu_reflect_copy(&root_type, &b, &a));
        CHECK(cu_reflect_equal(&root_type, &a, &b));
        switch (which) {
        case 0: b.on = false; break;
        case 1: b.seed++; break;
        case 2: b.big = (1ull << 60) + 1; a.big = (1ull << 60); break; /* beyond double precision */
        case 3: b.name[4] = 'x'; break;
        case 4: b.colour = 1; break;
        case 5: b.main.pos[2] = 2; break;
        case 6: b.main.leaves_fixed[1].k = 1; break;
        case 7: b.nodes[0].pos[2] = 0; break;
        case 8: b.nodes[1].kids[1].k = 3; break;
        case 9: CHECK(cu_reflect_array_resize(cu_reflect_field(&node_type, "kids"), &b.nodes[1], 4)); break;
        case 10: b.runtime = 99; break;
        }
        CHECK_MSG(!cu_reflect_equal(&root_type, &a, &b), "change %d not seen", which);
        if (which == 10) CHECK(cu_reflect_equal_except(&root_type, &a, &b, CU_FIELD_NOSAVE));
        if (which == 2) a.big = 9;
        cu_reflect_free(&root_type, &b);
    }
    cu_reflect_free(&root_type, &a);
}

TEST(reflect, field_lookup_and_numbers) {
    root r;
    cu_reflect_defaults(&root_type, &r);
    const cu_field *f = cu_reflect_field(&root_type, "seed");
    CHECK(f != NULL);
    CHECK(cu_reflect_field(&root_type, "nope") == NULL);
    CHECK(cu_reflect_field(&root_type, NULL) == NULL);
    CHECK(cu_reflect_in_range(f, 1000));
    CHECK(!cu_reflect_in_range(f, 1001));
    CHECK(cu_reflect_in_range(cu_reflect_field(&leaf_type, "k"), -1e9)); /* min > max: no check */
    CHECK(cu_reflect_set_number(f, &r, 0, 77));
    CHECK_EQ_INT(r.seed, 77);
    double v = 0;
    CHECK(cu_reflect_get_number(f, &r, 0, &v));
    CHECK_NEAR(v, 77, 0);
    CHECK(!cu_reflect_get_number(f, &r, 1, &v)); /* index past count */
    CHECK(!cu_reflect_get_number(cu_reflect_field(&root_type, "name"), &r, 0, &v));
    const cu_field *pos = cu_reflect_field(&node_type, "pos");
    CHECK(cu_reflect_set_number(pos, &r.main, 2, -3.5));
    CHECK_NEAR(r.main.pos[2], -3.5, 0);
    CHECK(pos->units && !strcmp(pos->units, "m"));
    CHECK(cu_reflect_ptr(pos, &r.main) == (void *)r.main.pos);
    CHECK_EQ_INT(cu_reflect_scalar_size(CU_F_F32), sizeof(float));
    CHECK_EQ_INT(cu_reflect_scalar_size(CU_F_STRUCT), 0);
    cu_reflect_free(&root_type, &r);
}

TEST(reflect, dotted_paths_find_the_holder_and_the_section) {
    root r;
    cu_reflect_defaults(&root_type, &r);
    void *holder = NULL, *sobj = NULL;
    const cu_field *sec = NULL;
    const cu_field *f = cu_reflect_path(&root_type, &r, "main.pos", &holder, &sec, &sobj);
    CHECK(f == cu_reflect_field(&node_type, "pos"));
    CHECK(holder == (void *)&r.main);
    CHECK(sec == cu_reflect_field(&root_type, "main") && sobj == (void *)&r); /* through an optional section */
    f = cu_reflect_path(&root_type, &r, "seed", &holder, &sec, &sobj);
    CHECK(f == cu_reflect_field(&root_type, "seed") && holder == (void *)&r && sec == NULL);
    CHECK(cu_reflect_path(&root_type, NULL, "main.pos", NULL, NULL, NULL) == cu_reflect_field(&node_type, "pos"));
    CHECK(cu_reflect_path(&root_type, &r, "main.nope", &holder, NULL, NULL) == NULL);
    CHECK(cu_reflect_path(&root_type, &r, "seed.x", &holder, NULL, NULL) == NULL); /* through a number */
    CHECK(cu_reflect_path(&root_type, &r, "", &holder, NULL, NULL) == NULL);
    char longp[300];
    memset(longp, 'a', sizeof longp - 1);
    longp[sizeof longp - 1] = 0;
    CHECK(cu_reflect_path(&root_type, &r, longp, &holder, NULL, NULL) == NULL);
    cu_reflect_free(&root_type, &r);
}

TEST(reflect, enum_names) {
    CHECK_STR(cu_reflect_enum_name(colour_items, 5), "blue");
    CHECK(cu_reflect_enum_name(colour_items, 2) == NULL);
    CHECK_EQ_INT(cu_reflect_enum_value(colour_items, "green"), 1);
    CHECK_EQ_INT(cu_reflect_enum_value(colour_items, "purple"), -1);
    CHECK_EQ_INT(cu_reflect_enum_value(NULL, "red"), -1);
    CHECK(cu_reflect_enum_name(NULL, 0) == NULL);
}
