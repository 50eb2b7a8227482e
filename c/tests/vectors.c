/* tlpm_test_vectors GEOMETRY.toml SERVICE DIR: runs every op on the row-major inputs in
 * DIR/<op>.in in process (DIR/<op>.local) and through the server on SERVICE (DIR/<op>.client;
 * SERVICE "-": in process only). An output file holds the call's double arrays, then its
 * uint32 arrays, raw, in the order of the C signature. The Rust test that drives it compares
 * them with the Rust client's answers bit for bit. */
#include "tlpm.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    void *buf = malloc(n > 0 ? (size_t)n : 1);
    if (buf && n > 0 && fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    fclose(f);
    *len = (size_t)n;
    return buf;
}

static int write_parts(const char *path, const void *a, size_t alen, const void *b, size_t blen, const void *c,
                       size_t clen) {
    FILE *f = fopen(path, "wb");
    if (!f) return 1;
    int bad = (alen && fwrite(a, 1, alen, f) != alen) || (blen && fwrite(b, 1, blen, f) != blen) ||
              (clen && fwrite(c, 1, clen, f) != clen);
    return fclose(f) != 0 || bad;
}

static void fail(const char *what, int code) {
    fprintf(stderr, "%s: error %d: %s\n", what, code, tlpm_last_error());
    exit(2);
}

/* Runs one op on `in` (n rows) in process (c == NULL) or through c; writes `out`. */
static void run(const tlpm_geometry *g, tlpm_client *c, const char *op, const double *in, size_t n, const char *out) {
    int rc = 0;
    if (!strcmp(op, "ik")) {
        double *l = calloc(3 * n + 1, 8), *phi = calloc(3 * n + 1, 8);
        uint32_t *st = calloc(n + 1, 4);
        rc = c ? tlpm_client_ik(c, in, n, l, phi, st) : tlpm_ik(g, in, n, l, phi, st);
        if (rc) fail(op, rc);
        if (write_parts(out, l, 24 * n, phi, 24 * n, st, 4 * n)) fail(out, -100);
        free(l), free(phi), free(st);
    } else if (!strcmp(op, "fk_all")) {
        double *p = calloc(16 * 7 * n + 1, 8);
        uint32_t *ss = calloc(16 * n + 1, 4), *st = calloc(n + 1, 4);
        rc = c ? tlpm_client_fk_all(c, in, n, p, ss, st) : tlpm_fk_all(g, in, n, p, ss, st);
        if (rc) fail(op, rc);
        if (write_parts(out, p, 16 * 7 * 8 * n, ss, 16 * 4 * n, st, 4 * n)) fail(out, -100);
        free(p), free(ss), free(st);
    } else if (!strcmp(op, "fk_track")) {
        double *p = calloc(7 * n + 1, 8);
        uint32_t *st = calloc(n + 1, 4);
        const double *hints = in + 6 * n;
        rc = c ? tlpm_client_fk_track(c, in, hints, n, p, st) : tlpm_fk_track(g, in, hints, n, p, st);
        if (rc) fail(op, rc);
        if (write_parts(out, p, 56 * n, st, 4 * n, NULL, 0)) fail(out, -100);
        free(p), free(st);
    } else if (!strcmp(op, "jacobian")) {
        double *j = calloc(TLPM_JACOBIAN_COLS * n + 1, 8);
        uint32_t *st = calloc(n + 1, 4);
        rc = c ? tlpm_client_jacobian(c, in, n, j, st) : tlpm_jacobian(g, in, n, j, st);
        if (rc) fail(op, rc);
        if (write_parts(out, j, TLPM_JACOBIAN_COLS * 8 * n, st, 4 * n, NULL, 0)) fail(out, -100);
        free(j), free(st);
    } else {
        double *k = calloc(TLPM_CHECK_COLS * n + 1, 8);
        uint32_t *st = calloc(n + 1, 4);
        rc = c ? tlpm_client_check(c, in, n, k, st) : tlpm_check(g, in, n, k, st);
        if (rc) fail(op, rc);
        if (write_parts(out, k, TLPM_CHECK_COLS * 8 * n, st, 4 * n, NULL, 0)) fail(out, -100);
        free(k), free(st);
    }
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s GEOMETRY.toml SERVICE|- DIR\n", argv[0]);
        return 64;
    }
    tlpm_geometry *g = NULL;
    int rc = tlpm_geometry_load(argv[1], &g);
    if (rc) fail("tlpm_geometry_load", rc);
    tlpm_client *c = NULL;
    if (strcmp(argv[2], "-")) {
        rc = tlpm_client_connect(argv[2], &c);
        if (rc) fail("tlpm_client_connect", rc);
        tlpm_geometry *served = NULL;
        rc = tlpm_client_geometry(c, &served);
        if (rc) fail("tlpm_client_geometry", rc);
        uint64_t a = 0, b = 1;
        tlpm_geometry_fingerprint(g, &a);
        tlpm_geometry_fingerprint(served, &b);
        tlpm_geometry_free(served);
        if (a != b) {
            fprintf(stderr, "the server serves geometry %016llx, the file is %016llx\n", (unsigned long long)b,
                    (unsigned long long)a);
            return 3;
        }
    }
    static const char *ops[] = {"ik", "fk_all", "fk_track", "jacobian", "check"};
    static const size_t cols[] = {7, 6, 13, 7, 7};
    char path[4096];
    for (size_t k = 0; k < 5; k++) {
        snprintf(path, sizeof path, "%s/%s.in", argv[3], ops[k]);
        size_t len = 0;
        double *in = read_file(path, &len);
        if (!in) {
            fprintf(stderr, "cannot read %s\n", path);
            return 2;
        }
        size_t n = len / (8 * cols[k]);
        snprintf(path, sizeof path, "%s/%s.local", argv[3], ops[k]);
        run(g, NULL, ops[k], in, n, path);
        if (k == 0) {
            /* IK of one row at a time (the per-pose path) gives the batch's bits. */
            double l[3], phi[3], lb[3], phib[3];
            uint32_t st, stb;
            double *lall = calloc(3 * n + 1, 8), *phiall = calloc(3 * n + 1, 8);
            uint32_t *stall = calloc(n + 1, 4);
            if (tlpm_ik(g, in, n, lall, phiall, stall)) fail("ik", -1);
            for (size_t r = 0; r < n; r++) {
                if (tlpm_ik(g, in + 7 * r, 1, l, phi, &st)) fail("ik of one row", -1);
                memcpy(lb, lall + 3 * r, sizeof lb);
                memcpy(phib, phiall + 3 * r, sizeof phib);
                stb = stall[r];
                if (memcmp(l, lb, sizeof l) || memcmp(phi, phib, sizeof phi) || st != stb) {
                    fprintf(stderr, "ik row %zu: one row at a time differs from the batch\n", r);
                    return 3;
                }
            }
            free(lall), free(phiall), free(stall);
        }
        if (c) {
            snprintf(path, sizeof path, "%s/%s.client", argv[3], ops[k]);
            run(g, c, ops[k], in, n, path);
        }
        printf("%s: %zu rows\n", ops[k], n);
        free(in);
    }
    tlpm_client_free(c);
    tlpm_geometry_free(g);
    return 0;
}
