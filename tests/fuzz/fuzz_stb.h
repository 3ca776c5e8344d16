/* fuzz_stb.h — the instrumented private copy of stb_image used by the fuzz targets (fuzz_stb.c). */
#ifndef CU_FUZZ_STB_H
#define CU_FUZZ_STB_H

int cu_fuzz_stbi_info(const unsigned char *buf, int len, int *w, int *h, int *n);
unsigned char *cu_fuzz_stbi_load(const unsigned char *buf, int len, int *w, int *h, int *n, int req);
void cu_fuzz_stbi_free(void *p);

#endif
