/* tlpm_test_gone SERVICE: calls IK back to back until a call fails; prints
 * "gone CODE WALL_US" (CLOCK_REALTIME µs of the failure) and then reconnects: it tries to
 * connect every 20 ms (for at most 30 s) and prints "reconnected" after a call succeeds. The
 * driver kills the server with SIGKILL and starts another. */
#define _POSIX_C_SOURCE 200809L
#include "tlpm.h"

#include <stdio.h>
#include <time.h>

static long long wall_us(void) {
    struct timespec t;
    clock_gettime(CLOCK_REALTIME, &t);
    return (long long)t.tv_sec * 1000000 + t.tv_nsec / 1000;
}

int main(int argc, char **argv) {
    if (argc != 2) return 64;
    tlpm_client *c = NULL;
    if (tlpm_client_connect(argv[1], &c)) {
        fprintf(stderr, "connect: %s\n", tlpm_last_error());
        return 2;
    }
    const double home[7] = {0, 0, 0, 1, 0, 0, 0};
    double l[3], phi[3];
    uint32_t st;
    printf("connected\n");
    fflush(stdout);
    int rc;
    long long start = wall_us();
    while ((rc = tlpm_client_ik(c, home, 1, l, phi, &st)) == TLPM_OK) {
        if (wall_us() - start > 60000000) return 3;
    }
    printf("gone %d %lld %s\n", rc, wall_us(), tlpm_last_error());
    fflush(stdout);
    tlpm_client_free(c);
    c = NULL;
    struct timespec pause = {0, 20000000};
    long long t0 = wall_us();
    while (wall_us() - t0 < 30000000) {
        if (tlpm_client_connect(argv[1], &c) == TLPM_OK) {
            if (tlpm_client_ik(c, home, 1, l, phi, &st) == TLPM_OK) {
                printf("reconnected\n");
                tlpm_client_free(c);
                return 0;
            }
            tlpm_client_free(c);
            c = NULL;
        }
        nanosleep(&pause, NULL);
    }
    printf("no server came back\n");
    return 4;
}
