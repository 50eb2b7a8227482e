/* tlpm_test_errors [SERVICE]: bad input gets its error code and a message, and nothing
 * crashes: NULL pointers, n beyond TLPM_MAX_ROWS, bad service names, missing and garbled
 * geometry files, the panic path; n = 0 is a no-op. With SERVICE (a running server): the thread
 * rules (a client refused on another thread; one geometry shared by threads gives the same
 * bits; error messages are per thread). Prints one line per check; exit 1 on the first miss. */
#define _POSIX_C_SOURCE 200809L
#include "tlpm.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int checks = 0;

#define CHECK(cond, ...)                                                         \
    do {                                                                         \
        checks++;                                                                \
        if (!(cond)) {                                                           \
            fprintf(stderr, "FAIL line %d: ", __LINE__);                         \
            fprintf(stderr, __VA_ARGS__);                                        \
            fprintf(stderr, " (last error: %s)\n", tlpm_last_error());           \
            exit(1);                                                             \
        }                                                                        \
    } while (0)

static int has(const char *hay, const char *needle) { return strstr(hay, needle) != NULL; }

static const double home[7] = {0, 0, 0, 1, 0, 0, 0};

static void write_file(const char *path, const char *text) {
    FILE *f = fopen(path, "w");
    if (!f || fputs(text, f) < 0 || fclose(f) != 0) {
        fprintf(stderr, "cannot write %s\n", path);
        exit(2);
    }
}

struct shared {
    const tlpm_geometry *g;
    tlpm_client *c;
    int client_rc;
    double l[3 * 64];
    int rc;
};

static void *other_thread(void *arg) {
    struct shared *s = arg;
    double phi[3], l[3];
    uint32_t st;
    /* The client of another thread is refused, cleanly. */
    s->client_rc = tlpm_client_ik(s->c, home, 1, l, phi, &st);
    /* The shared geometry computes here as on the main thread. */
    double poses[7 * 64], phis[3 * 64];
    uint32_t sts[64];
    for (int r = 0; r < 64; r++) {
        const double p[7] = {r - 32.0, 0.5 * r, 10.0 + r, 1, 0, 0, 0};
        memcpy(poses + 7 * r, p, sizeof p);
    }
    s->rc = tlpm_ik(s->g, poses, 64, s->l, phis, sts);
    return NULL;
}

int main(int argc, char **argv) {
    const char *service = argc > 1 ? argv[1] : NULL;
    tlpm_geometry *g = NULL;
    CHECK(!strcmp(tlpm_last_error(), ""), "no error yet");
    CHECK(tlpm_geometry_default(NULL) == TLPM_ERR_INVALID_ARGUMENT, "geometry_default(NULL)");
    CHECK(has(tlpm_last_error(), "NULL"), "the message says NULL");
    CHECK(tlpm_geometry_default(&g) == TLPM_OK && g, "geometry_default");

    double l[3], phi[3];
    uint32_t st = 0;
    /* NULL pointers. */
    CHECK(tlpm_ik(NULL, home, 1, l, phi, &st) == TLPM_ERR_INVALID_ARGUMENT, "NULL geometry");
    CHECK(has(tlpm_last_error(), "geometry is NULL"), "message names the geometry");
    CHECK(tlpm_ik(g, NULL, 1, l, phi, &st) == TLPM_ERR_INVALID_ARGUMENT, "NULL poses");
    CHECK(tlpm_ik(g, home, 1, l, NULL, &st) == TLPM_ERR_INVALID_ARGUMENT, "NULL phi");
    CHECK(tlpm_ik(g, home, 1, l, phi, NULL) == TLPM_ERR_INVALID_ARGUMENT, "NULL status");
    double p16[16 * 7];
    uint32_t s16[16];
    CHECK(tlpm_fk_all(g, NULL, 1, p16, s16, &st) == TLPM_ERR_INVALID_ARGUMENT, "fk_all NULL inputs");
    CHECK(tlpm_fk_track(g, l, NULL, 1, p16, &st) == TLPM_ERR_INVALID_ARGUMENT, "fk_track NULL hints");
    CHECK(tlpm_jacobian(g, home, 1, NULL, &st) == TLPM_ERR_INVALID_ARGUMENT, "jacobian NULL out");
    CHECK(tlpm_check(g, home, 1, NULL, &st) == TLPM_ERR_INVALID_ARGUMENT, "check NULL out");
    CHECK(tlpm_client_ik(NULL, home, 1, l, phi, &st) == TLPM_ERR_INVALID_ARGUMENT, "NULL client");
    CHECK(tlpm_geometry_fingerprint(g, NULL) == TLPM_ERR_INVALID_ARGUMENT, "fingerprint NULL out");
    /* n beyond the limit: refused before any array is touched. */
    CHECK(tlpm_ik(g, home, TLPM_MAX_ROWS + 1, l, phi, &st) == TLPM_ERR_INVALID_ARGUMENT, "n > TLPM_MAX_ROWS");
    CHECK(has(tlpm_last_error(), "limit"), "message names the limit");
    CHECK(tlpm_ik(g, home, (size_t)-1, l, phi, &st) == TLPM_ERR_INVALID_ARGUMENT, "n = SIZE_MAX");
    /* n = 0: a no-op that succeeds, with or without arrays. */
    CHECK(tlpm_ik(g, NULL, 0, NULL, NULL, NULL) == TLPM_OK, "n = 0 with NULL arrays");
    CHECK(tlpm_fk_all(g, home, 0, p16, s16, &st) == TLPM_OK, "n = 0");
    /* A bad row is flagged, the rest answered. */
    double two[14] = {0, 0, 0, 1, 0, 0, 0, 0.0 / 0.0, 0, 0, 1, 0, 0, 0};
    double l2[6], phi2[6];
    uint32_t st2[2];
    CHECK(tlpm_ik(g, two, 2, l2, phi2, st2) == TLPM_OK, "a batch with a NaN row");
    /* Working modes: NULL and the geometry's own modes give tlpm_ik's bits, other modes other
     * angles, a mode other than +-1 is refused. */
    double mp[7 * 16], l0[48], p0[48], l1[48], p1[48], lm[48], pm[48];
    uint32_t s0[16], s1[16], sm[16];
    for (int r = 0; r < 16; r++) {
        const double p[7] = {8.0 * r - 60, 3.0 * r - 20, 40.0 + 5 * r, 1, 0, 0, 0};
        memcpy(mp + 7 * r, p, sizeof p);
    }
    const int own[3] = {1, 1, 1}, other[3] = {1, -1, 1}, bad_modes[3] = {1, 2, 1};
    CHECK(tlpm_ik(g, mp, 16, l0, p0, s0) == TLPM_OK, "ik of 16 poses");
    CHECK(tlpm_ik_modes(g, mp, 16, NULL, l1, p1, s1) == TLPM_OK && !memcmp(l0, l1, sizeof l0) &&
              !memcmp(p0, p1, sizeof p0) && !memcmp(s0, s1, sizeof s0),
          "NULL modes: the geometry's, bit for bit");
    CHECK(tlpm_ik_modes(g, mp, 16, own, l1, p1, s1) == TLPM_OK && !memcmp(p0, p1, sizeof p0) && !memcmp(s0, s1, sizeof s0),
          "the geometry's own modes, bit for bit");
    CHECK(tlpm_ik_modes(g, mp, 16, other, lm, pm, sm) == TLPM_OK && memcmp(p0, pm, sizeof p0) != 0,
          "other modes give other rotary angles");
    double lb[48], pb[48];
    uint32_t sb[16];
    CHECK(tlpm_ik_modes(g, mp, 16, bad_modes, lb, pb, sb) == TLPM_ERR_INVALID_ARGUMENT, "a mode of 2 is refused");
    CHECK(has(tlpm_last_error(), "modes"), "the message names the modes");
    CHECK(st2[0] == TLPM_STATUS_OK && (st2[1] & TLPM_STATUS_INVALID_INPUT), "the NaN row flagged: %u %u", st2[0],
          st2[1]);

    /* Service names. */
    tlpm_client *c = NULL;
    CHECK(tlpm_client_connect(NULL, &c) == TLPM_ERR_INVALID_ARGUMENT, "NULL service");
    CHECK(tlpm_client_connect("", &c) == TLPM_ERR_INVALID_ARGUMENT, "empty service name");
    CHECK(tlpm_client_connect("bad/name", &c) == TLPM_ERR_INVALID_ARGUMENT, "service name with a slash");
    CHECK(has(tlpm_last_error(), "service name"), "message names the service name");
    CHECK(tlpm_client_connect("tlpm-c-test-nobody-serves-this", &c) == TLPM_ERR_NO_SERVER, "no server");
    CHECK(has(tlpm_last_error(), "no tlpm-server"), "message says no server");
    CHECK(c == NULL, "no client on failure");
    CHECK(tlpm_client_connect("x", NULL) == TLPM_ERR_INVALID_ARGUMENT, "NULL out client");
    tlpm_client_options bad = {-1.0};
    CHECK(tlpm_client_connect_with("x", &bad, &c) == TLPM_ERR_INVALID_ARGUMENT, "negative timeout");

    /* Geometry files. */
    tlpm_geometry *h = NULL;
    CHECK(tlpm_geometry_load("/nonexistent/robot.toml", &h) == TLPM_ERR_GEOMETRY, "missing file");
    CHECK(has(tlpm_last_error(), "/nonexistent/robot.toml"), "message names the file");
    CHECK(tlpm_geometry_load(NULL, &h) == TLPM_ERR_INVALID_ARGUMENT, "NULL path");
    char path[256];
    snprintf(path, sizeof path, "/tmp/tlpm-c-errors-%ld.toml", (long)getpid());
    write_file(path, "L = [300, 300\nh = ");
    CHECK(tlpm_geometry_load(path, &h) == TLPM_ERR_GEOMETRY, "garbled TOML");
    write_file(path, "l_min = 300.0\nl_max = 100.0\n");
    CHECK(tlpm_geometry_load(path, &h) == TLPM_ERR_GEOMETRY, "l_min above l_max");
    CHECK(has(tlpm_last_error(), "l_min") || has(tlpm_last_error(), "l_max"), "message names the key");
    write_file(path, "h = \"tall\"\n");
    CHECK(tlpm_geometry_load(path, &h) == TLPM_ERR_GEOMETRY, "a string where a number belongs");
    CHECK(has(tlpm_last_error(), "h"), "message names the key h");
    write_file(path, "no_such_key = 1\n");
    CHECK(tlpm_geometry_load(path, &h) == TLPM_ERR_GEOMETRY, "unknown key");
    CHECK(has(tlpm_last_error(), "no_such_key"), "message names the unknown key");
    write_file(path, "h = [590, 600, 584]\n");
    CHECK(tlpm_geometry_load(path, &h) == TLPM_OK && h, "a per-limb h loads");
    uint64_t fa = 0, fb = 0;
    tlpm_geometry_fingerprint(g, &fa);
    tlpm_geometry_fingerprint(h, &fb);
    CHECK(fa != fb, "another geometry, another fingerprint");
    tlpm_geometry_free(h);
    remove(path);
    tlpm_geometry_free(NULL);
    tlpm_client_free(NULL);

    /* The panic path. */
    CHECK(tlpm_internal_test_panic() == TLPM_ERR_INTERNAL, "a panic is TLPM_ERR_INTERNAL");
    CHECK(has(tlpm_last_error(), "panic"), "the message says panic");
    CHECK(tlpm_ik(g, home, 1, l, phi, &st) == TLPM_OK && st == 0, "the library works after a panic");

    if (service) {
        CHECK(tlpm_client_connect(service, &c) == TLPM_OK && c, "connect to %s", service);
        CHECK(tlpm_client_ik(c, home, 1, l, phi, &st) == TLPM_OK, "a call on the connecting thread");
        struct shared s = {g, c, 0, {0}, -99};
        CHECK(tlpm_ik(g, NULL, 1, l, phi, &st) == TLPM_ERR_INVALID_ARGUMENT, "an error on this thread");
        pthread_t t;
        CHECK(pthread_create(&t, NULL, other_thread, &s) == 0, "pthread_create");
        pthread_join(t, NULL);
        CHECK(s.client_rc == TLPM_ERR_INVALID_ARGUMENT, "a client used on another thread is refused: %d", s.client_rc);
        CHECK(has(tlpm_last_error(), "NULL"), "this thread's message is its own (not the other thread's)");
        CHECK(s.rc == TLPM_OK, "the shared geometry computes on another thread");
        double poses[7 * 64], mine[3 * 64], phis[3 * 64];
        uint32_t sts[64];
        for (int r = 0; r < 64; r++) {
            const double p[7] = {r - 32.0, 0.5 * r, 10.0 + r, 1, 0, 0, 0};
            memcpy(poses + 7 * r, p, sizeof p);
        }
        CHECK(tlpm_ik(g, poses, 64, mine, phis, sts) == TLPM_OK, "ik here");
        CHECK(!memcmp(mine, s.l, sizeof mine), "the same bits on both threads");
        CHECK(tlpm_client_ik(c, home, 1, l, phi, &st) == TLPM_OK, "the client still works on its thread");
        CHECK(tlpm_client_ik_modes(c, mp, 16, other, lb, pb, sb) == TLPM_OK && !memcmp(lb, lm, sizeof lb) &&
                  !memcmp(pb, pm, sizeof pb) && !memcmp(sb, sm, sizeof sb),
              "other modes through the server: the in-process bits");
        CHECK(tlpm_client_ik_modes(c, mp, 16, bad_modes, lb, pb, sb) == TLPM_ERR_INVALID_ARGUMENT, "a bad mode, refused before sending");
        tlpm_client_free(c);
    }
    tlpm_geometry_free(g);
    printf("errors: %d checks passed%s\n", checks, service ? " (with a server)" : "");
    return 0;
}
