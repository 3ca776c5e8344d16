// test_headers.cpp — the public header compiled as C++ (-pedantic -Werror) by
// systems/api/test_headers.cmake: extern "C", no C-only constructs in the declarations.
#include CU_HEADER

int cu_headers_probe();
int cu_headers_probe() {
    cumulus_world w = {0};
    cumulus_cloud c = {0};
    cumulus_world_desc d = cumulus_world_desc();
    d.threads = 2;
    cumulus_result (*fn)(cumulus_world, double, const cumulus_camera *) = cumulus_update;
    (void)fn;
    return static_cast<int>(w.id + c.id) + d.threads;
}
