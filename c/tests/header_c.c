/* The header compiles as C11 with -Wall -Wextra -Werror -pedantic, and its constants agree
 * with the library (a wrong constant fails here, not in a caller). */
#include "tlpm.h"

#include <stdio.h>
#include <string.h>

int main(void) {
    tlpm_geometry *g = NULL;
    if (tlpm_geometry_default(&g) != TLPM_OK) return 1;
    const double home[TLPM_POSE_COLS] = {0, 0, 0, 1, 0, 0, 0};
    double j[TLPM_JACOBIAN_COLS], k[TLPM_CHECK_COLS];
    uint32_t st = 99;
    if (tlpm_jacobian(g, home, 1, j, &st) != TLPM_OK || st != TLPM_STATUS_OK) return 2;
    if (!(j[TLPM_JACOBIAN_COND_JDIR] >= 1.0)) return 3;
    if (tlpm_check(g, home, 1, k, &st) != TLPM_OK || k[TLPM_CHECK_ANGLE_OK] != 1.0 || k[TLPM_CHECK_DISTANCE_OK] != 1.0)
        return 4;
    /* A pose far out of reach is flagged, not an error. */
    const double far[TLPM_POSE_COLS] = {5000, 0, 0, 1, 0, 0, 0};
    double l[3], phi[3];
    if (tlpm_ik(g, far, 1, l, phi, &st) != TLPM_OK || !(st & (TLPM_STATUS_UNREACHABLE | TLPM_STATUS_OUT_OF_STROKE)))
        return 5;
    tlpm_geometry_free(g);
    printf("header ok (C11), tlpm %s\n", tlpm_version());
    return strlen(tlpm_version()) > 0 ? 0 : 6;
}
