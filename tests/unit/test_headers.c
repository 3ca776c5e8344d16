/* test_headers.c — compiled alone as C99 and C11 (-pedantic -Werror) by systems/api/test_headers.cmake:
 * the public header must stand alone and use only what the language version has. */
#include CU_HEADER

int cu_headers_probe(void);
int cu_headers_probe(void) {
    cumulus_world w = {0};
    cumulus_cloud c = {0};
    cumulus_world_desc d = {0};
    cumulus_camera cam = {{0, 0, 0}, {0, 1, 0}, 60, 1, 0, 0};
    (void)d;
    (void)cam;
    return (int)(w.id + c.id);
}
