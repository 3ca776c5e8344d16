/* rng.h — integer-only random numbers, identical on every machine and compiler (header only).
 * splitmix64 for hashing/seeding, PCG32 for streams. No floating point until the final
 * conversion, which is exact (24 or 53 bits / 2^n). */
#ifndef CU_RNG_H
#define CU_RNG_H

#include <stdint.h>

static inline uint64_t cu_splitmix64(uint64_t x) {
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

/* Hash of several integers (order matters). */
static inline uint64_t cu_hash3(uint64_t a, uint64_t b, uint64_t c) {
    return cu_splitmix64(a ^ cu_splitmix64(b ^ cu_splitmix64(c)));
}

typedef struct cu_rng { uint64_t state, inc; } cu_rng;

static inline uint32_t cu_rng_u32(cu_rng *r) {
    uint64_t old = r->state;
    r->state = old * 6364136223846793005ull + r->inc;
    uint32_t xs = (uint32_t)(((old >> 18u) ^ old) >> 27u);
    uint32_t rot = (uint32_t)(old >> 59u);
    return (xs >> rot) | (xs << ((-rot) & 31u));
}

static inline cu_rng cu_rng_seed(uint64_t seed, uint64_t stream) {
    cu_rng r;
    r.state = 0;
    r.inc = (cu_splitmix64(stream) << 1u) | 1u;
    cu_rng_u32(&r);
    r.state += cu_splitmix64(seed);
    cu_rng_u32(&r);
    return r;
}

/* Uniform in [0, 1) with 53 bits. */
static inline double cu_rng_f64(cu_rng *r) {
    uint64_t hi = cu_rng_u32(r), lo = cu_rng_u32(r);
    return (double)(((hi << 32) | lo) >> 11) * (1.0 / 9007199254740992.0);
}

#endif
