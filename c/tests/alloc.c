/* tlpm_test_alloc SERVICE: counts heap allocations around 10 000 calls after a warm-up, in
 * process and through a client (malloc, calloc, realloc and friends interposed here; the Rust
 * library's allocations go through them too). Prints the counts; exit 1 unless both are 0. */
#define _GNU_SOURCE
#include "tlpm.h"

#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
extern void *__libc_memalign(size_t, size_t);
extern void __libc_free(void *);

static atomic_long allocations;
static atomic_int counting;

static int trap = -1;

static void count(void) {
    if (!atomic_load(&counting)) return;
    atomic_fetch_add(&allocations, 1);
    /* TLPM_ALLOC_TRAP=1: stop in a debugger at the first counted allocation. */
    if (trap < 0) trap = getenv("TLPM_ALLOC_TRAP") != NULL;
    if (trap) raise(SIGTRAP);
}
void *malloc(size_t n) {
    count();
    return __libc_malloc(n);
}
void *calloc(size_t a, size_t b) {
    count();
    return __libc_calloc(a, b);
}
void *realloc(void *p, size_t n) {
    count();
    return __libc_realloc(p, n);
}
void *memalign(size_t a, size_t n) {
    count();
    return __libc_memalign(a, n);
}
void *aligned_alloc(size_t a, size_t n) {
    count();
    return __libc_memalign(a, n);
}
int posix_memalign(void **out, size_t a, size_t n) {
    count();
    *out = __libc_memalign(a, n);
    return *out ? 0 : 12;
}
void free(void *p) { __libc_free(p); }

#define ROWS 16

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s SERVICE\n", argv[0]);
        return 64;
    }
    tlpm_geometry *g = NULL;
    tlpm_client *c = NULL;
    if (tlpm_geometry_default(&g) || tlpm_client_connect(argv[1], &c)) {
        fprintf(stderr, "setup: %s\n", tlpm_last_error());
        return 2;
    }
    double poses[7 * ROWS], l[3 * ROWS], phi[3 * ROWS], x[6 * ROWS], hint[7 * ROWS], tracked[7 * ROWS];
    double jac[TLPM_JACOBIAN_COLS * ROWS];
    uint32_t st[ROWS];
    for (int r = 0; r < ROWS; r++) {
        const double p[7] = {2.0 * r, -r, 5.0 + r, 1, 0, 0, 0};
        memcpy(poses + 7 * r, p, sizeof p);
    }
    long counts[2];
    for (int through = 0; through < 2; through++) {
        /* Warm-up: the first calls size the thread's scratch (in process) and the shared-memory
         * segments (client). */
        for (int k = 0; k < 10; k++) {
            int rc = through ? tlpm_client_ik(c, poses, ROWS, l, phi, st) : tlpm_ik(g, poses, ROWS, l, phi, st);
            for (size_t r = 0; r < ROWS && !rc; r++) {
                memcpy(x + 6 * r, l + 3 * r, 3 * sizeof(double));
                memcpy(x + 6 * r + 3, phi + 3 * r, 3 * sizeof(double));
            }
            if (!rc) rc = through ? tlpm_client_fk_track(c, x, poses, ROWS, tracked, st) : tlpm_fk_track(g, x, poses, ROWS, tracked, st);
            if (!rc) rc = through ? tlpm_client_jacobian(c, poses, ROWS, jac, st) : tlpm_jacobian(g, poses, ROWS, jac, st);
            if (rc) {
                fprintf(stderr, "warm-up: %s\n", tlpm_last_error());
                return 2;
            }
        }
        atomic_store(&allocations, 0);
        atomic_store(&counting, 1);
        int rc = 0;
        for (int k = 0; k < 10000 && !rc; k++) {
            size_t n = 1 + (size_t)k % ROWS;
            if (through) {
                rc = tlpm_client_ik(c, poses, n, l, phi, st);
            } else {
                rc = tlpm_ik(g, poses, n, l, phi, st);
            }
            if (!rc && k % 10 == 0) {
                for (size_t r = 0; r < n; r++) {
                    memcpy(x + 6 * r, l + 3 * r, 3 * sizeof(double));
                    memcpy(x + 6 * r + 3, phi + 3 * r, 3 * sizeof(double));
                }
                memcpy(hint, poses, 7 * n * sizeof(double));
                rc = through ? tlpm_client_fk_track(c, x, hint, n, tracked, st) : tlpm_fk_track(g, x, hint, n, tracked, st);
                if (!rc) rc = through ? tlpm_client_jacobian(c, poses, n, jac, st) : tlpm_jacobian(g, poses, n, jac, st);
            }
        }
        atomic_store(&counting, 0);
        if (rc) {
            fprintf(stderr, "call: %s\n", tlpm_last_error());
            return 2;
        }
        counts[through] = atomic_load(&allocations);
    }
    printf("allocations in 10000 calls: in process %ld, through the client %ld\n", counts[0], counts[1]);
    tlpm_client_free(c);
    tlpm_geometry_free(g);
    return counts[0] == 0 && counts[1] == 0 ? 0 : 1;
}
