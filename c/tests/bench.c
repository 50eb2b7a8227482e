/* tlpm_c_bench SERVICE [SECONDS]: the C API's round trips, medians of repeated timings:
 * tlpm_client_ik at n = 1, tlpm_ik at n = 1 and at n = 4096 (row-major in and out, the
 * transposition included). Prints "case n median_ns". The Rust figures to compare with come
 * from `tlpm bench` and `cargo bench -p tlpm-core` in the same sitting (docs/c.md). */
#define _POSIX_C_SOURCE 200809L
#include "tlpm.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static long long now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    long long x = *(const long long *)a, y = *(const long long *)b;
    return (x > y) - (x < y);
}

#define SAMPLES 2001

int main(int argc, char **argv) {
    if (argc < 2) return 64;
    tlpm_geometry *g = NULL;
    tlpm_client *c = NULL;
    if (tlpm_geometry_default(&g) || tlpm_client_connect(argv[1], &c)) {
        fprintf(stderr, "%s\n", tlpm_last_error());
        return 2;
    }
    size_t big = 4096;
    double *poses = malloc(7 * big * sizeof(double)), *l = malloc(3 * big * sizeof(double)),
           *phi = malloc(3 * big * sizeof(double));
    uint32_t *st = malloc(big * sizeof(uint32_t));
    srand(17);
    for (size_t r = 0; r < big; r++) {
        double p[7] = {rand() % 240 - 120.0, rand() % 240 - 120.0, rand() % 240 - 120.0, 1, 0, 0, 0};
        memcpy(poses + 7 * r, p, sizeof p);
    }
    static long long t[SAMPLES];
    struct {
        const char *name;
        int client;
        size_t n;
        int reps;
    } cases[] = {{"c-client-ik", 1, 1, 20}, {"c-local-ik", 0, 1, 200}, {"c-local-ik", 0, 4096, 1}};
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        for (int s = 0; s < SAMPLES; s++) {
            long long t0 = now_ns();
            for (int r = 0; r < cases[k].reps; r++) {
                int rc = cases[k].client ? tlpm_client_ik(c, poses, cases[k].n, l, phi, st)
                                         : tlpm_ik(g, poses, cases[k].n, l, phi, st);
                if (rc) {
                    fprintf(stderr, "%s\n", tlpm_last_error());
                    return 2;
                }
            }
            t[s] = (now_ns() - t0) / cases[k].reps;
        }
        qsort(t, SAMPLES, sizeof t[0], cmp);
        printf("%s %zu %lld\n", cases[k].name, cases[k].n, t[SAMPLES / 2]);
    }
    tlpm_client_free(c);
    tlpm_geometry_free(g);
    return 0;
}
