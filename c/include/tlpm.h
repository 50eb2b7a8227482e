/*
 * tlpm.h: the C API of tlpm, the kinematics of the TLPM six-DOF parallel robot (three
 * U-P-R-R-R limbs), in process or through a shared-memory tlpm-server.
 *
 * Every operation comes twice with the same arguments: tlpm_OP on a tlpm_geometry computes in
 * the calling thread, tlpm_client_OP on a tlpm_client asks the server. Both give the same bits.
 *
 * Arrays are row-major and float64 (units: mm and rad). Every call returns TLPM_OK (0) or a
 * negative TLPM_ERR_* code; tlpm_last_error() gives the calling thread's last message. No call
 * lets an exception or a Rust panic escape. Any n is accepted up to TLPM_MAX_ROWS; n = 0 is a
 * no-op that succeeds (its arrays may then be NULL).
 *
 * The library is libtlpm_c (.so and .a); docs/c.md documents the layouts, the thread rules and
 * how to build and link.
 */
#ifndef TLPM_H
#define TLPM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- Return codes ---- */
#define TLPM_OK 0
/* A NULL pointer, a bad length or an unusable name. */
#define TLPM_ERR_INVALID_ARGUMENT (-1)
/* A geometry file missing or invalid (the message names the key). */
#define TLPM_ERR_GEOMETRY (-2)
/* No server serves the service (or this process may not open it). */
#define TLPM_ERR_NO_SERVER (-3)
/* The server went away during the call (reported within 1 s). */
#define TLPM_ERR_SERVER_GONE (-4)
/* No answer within the client's timeout. */
#define TLPM_ERR_TIMEOUT (-5)
/* The server refused the request. */
#define TLPM_ERR_REFUSED (-6)
/* The server's geometry or protocol does not match this library. */
#define TLPM_ERR_MISMATCH (-7)
/* A Rust panic caught at the boundary (a bug: please report it with the message). */
#define TLPM_ERR_INTERNAL (-8)

/* ---- Per-row status bits (docs/model.md section 9) ---- */
#define TLPM_STATUS_OK 0u
#define TLPM_STATUS_INVALID_INPUT (1u << 0)
#define TLPM_STATUS_OUT_OF_STROKE (1u << 1)
#define TLPM_STATUS_ANGLE_OUT_OF_RANGE (1u << 2)
#define TLPM_STATUS_UNREACHABLE (1u << 3)
#define TLPM_STATUS_U_JOINT_SINGULAR (1u << 4)
#define TLPM_STATUS_POSITION_SINGULAR (1u << 5)
#define TLPM_STATUS_ORIENTATION_SINGULAR (1u << 6)
#define TLPM_STATUS_INVERSE_SINGULAR (1u << 7)
#define TLPM_STATUS_NO_ASSEMBLY (1u << 8)
#define TLPM_STATUS_NOT_CONVERGED (1u << 9)
#define TLPM_STATUS_INTERFERENCE (1u << 10)

/* ---- Layouts ---- */
/* The largest n of any call. */
#define TLPM_MAX_ROWS ((size_t)1 << 32)
/* Rows per request to a server; larger calls are sent in chunks, two in flight. */
#define TLPM_MAX_BATCH 65536
/* Rows per chunk of an in-process call: a thread allocates scratch only until its first call
 * of this many rows; after that, calls allocate nothing. */
#define TLPM_LOCAL_CHUNK_ROWS 256
/* Values per row of a pose: x, y, z (mm), qw, qx, qy, qz. Every pose in and out is the TCP pose in the
 * world frame of the geometry's [frame] table (docs/model.md section 2); without one, the platform pose
 * in the base frame. */
#define TLPM_POSE_COLS 7
/* Values per row of the inputs: l1, l2, l3 (mm), phi1, phi2, phi3 (rad). */
#define TLPM_INPUT_COLS 6
/* Assembly-mode slots per row of tlpm_fk_all (0-7 up branch, 8-15 down branch). */
#define TLPM_FK_SLOTS 16
/* Values per row of tlpm_jacobian: J (6x6 row-major, input rates -> twist), then: */
#define TLPM_JACOBIAN_COLS 41
#define TLPM_JACOBIAN_DET_JDIR 36
#define TLPM_JACOBIAN_DET_D 37
#define TLPM_JACOBIAN_DET_B 38
#define TLPM_JACOBIAN_COND_JDIR 39
#define TLPM_JACOBIAN_COND_ORIENT 40
/* Values per row of tlpm_check: theta1 x3, theta2 x3 (rad), Dz x3, Ds x3, Dzs x3 (mm), then: */
#define TLPM_CHECK_COLS 17
#define TLPM_CHECK_ANGLE_OK 15
#define TLPM_CHECK_DISTANCE_OK 16

/* ---- Handles ---- */
/* A robot's geometry. Immutable: one may be shared by any number of threads. */
typedef struct tlpm_geometry tlpm_geometry;
/* A connection to a tlpm-server. Use it on the thread that connected it only. */
typedef struct tlpm_client tlpm_client;

/* Options of tlpm_client_connect_with. */
typedef struct tlpm_client_options {
    /* Longest wait for an answer in seconds (0: the default, 10 s). */
    double timeout_s;
} tlpm_client_options;

/* The calling thread's last error message ("" if none); valid until its next failing call. */
const char *tlpm_last_error(void);
/* The library's version, "MAJOR.MINOR.PATCH". */
const char *tlpm_version(void);
/* Panics inside the boundary: returns TLPM_ERR_INTERNAL (to test a caller's error path). */
int tlpm_internal_test_panic(void);

/* ---- Geometry ---- */
/* The embedded default geometry. */
int tlpm_geometry_default(tlpm_geometry **out);
/* The geometry of a TOML file (the keys of docs/cli.md). TLPM_ERR_GEOMETRY if missing or bad. */
int tlpm_geometry_load(const char *toml_path, tlpm_geometry **out);
/* Frees a geometry; NULL is a no-op. */
void tlpm_geometry_free(tlpm_geometry *g);
/* The fingerprint a server checks requests against. */
int tlpm_geometry_fingerprint(const tlpm_geometry *g, uint64_t *out);

/* ---- Client ---- */
/* Connects to the tlpm-server on `service` ("tlpm" is the server's default). */
int tlpm_client_connect(const char *service, tlpm_client **out);
/* The same with options (NULL: the defaults). */
int tlpm_client_connect_with(const char *service, const tlpm_client_options *options, tlpm_client **out);
/* Closes a connection; NULL is a no-op. Call it on the connecting thread. */
void tlpm_client_free(tlpm_client *c);
/* The geometry the server serves (free it with tlpm_geometry_free). */
int tlpm_client_geometry(tlpm_client *c, tlpm_geometry **out);

/* ---- Operations (in process, then through a client) ---- */
/* IK: poses n x 7 -> l n x 3 (mm), phi n x 3 (rad), status n. */
int tlpm_ik(const tlpm_geometry *g, const double *poses, size_t n, double *l, double *phi, uint32_t *status);
int tlpm_client_ik(tlpm_client *c, const double *poses, size_t n, double *l, double *phi, uint32_t *status);
/* IK with other working modes: modes points to 3 ints, each 1 or -1 (limb i's IK branch), or is
 * NULL for the geometry's own; another value is TLPM_ERR_INVALID_ARGUMENT. Through a client the
 * modes travel in the request (protocol version 5). */
int tlpm_ik_modes(const tlpm_geometry *g, const double *poses, size_t n, const int *modes, double *l, double *phi,
                  uint32_t *status);
int tlpm_client_ik_modes(tlpm_client *c, const double *poses, size_t n, const int *modes, double *l, double *phi,
                         uint32_t *status);

/* Every assembly mode: inputs n x 6 -> poses n x 16 x 7 (slot s of row r at (16 r + s) * 7),
 * slot_status n x 16 (TLPM_STATUS_NO_ASSEMBLY: empty slot), status n. */
int tlpm_fk_all(const tlpm_geometry *g, const double *inputs, size_t n, double *poses, uint32_t *slot_status,
                uint32_t *status);
int tlpm_client_fk_all(tlpm_client *c, const double *inputs, size_t n, double *poses, uint32_t *slot_status,
                       uint32_t *status);

/* Tracking FK: inputs n x 6 and a hint pose per row, hints n x 7 -> poses n x 7, status n. */
int tlpm_fk_track(const tlpm_geometry *g, const double *inputs, const double *hints, size_t n, double *poses,
                  uint32_t *status);
int tlpm_client_fk_track(tlpm_client *c, const double *inputs, const double *hints, size_t n, double *poses,
                         uint32_t *status);

/* Jacobians: poses n x 7 -> jacobian n x TLPM_JACOBIAN_COLS, status n. */
int tlpm_jacobian(const tlpm_geometry *g, const double *poses, size_t n, double *jacobian, uint32_t *status);
int tlpm_client_jacobian(tlpm_client *c, const double *poses, size_t n, double *jacobian, uint32_t *status);

/* Interference check: poses n x 7 -> check n x TLPM_CHECK_COLS, status n. */
int tlpm_check(const tlpm_geometry *g, const double *poses, size_t n, double *check, uint32_t *status);
int tlpm_client_check(tlpm_client *c, const double *poses, size_t n, double *check, uint32_t *status);

#ifdef __cplusplus
}
#endif

#endif /* TLPM_H */
