//! # tlpm-c
//!
//! The C ABI of tlpm (`include/tlpm.h`; the C++ header `include/tlpm.hpp` wraps it): every
//! batch operation twice with the same arguments, in process on a `tlpm_geometry` and through a
//! `tlpm-server` on a `tlpm_client`. Arrays are row-major, as a C caller holds them; this crate
//! transposes them to and from the service's structure-of-arrays columns (through a client,
//! straight into and out of the shared-memory request and response).
//!
//! Every function returns 0 or a negative `TLPM_ERR_*` code and never lets a panic unwind into
//! C: each body runs under a guard that turns a panic into `TLPM_ERR_INTERNAL`. The message
//! of the thread's last failure is kept for `tlpm_last_error`.
//!
//! `docs/c.md` in the repository documents the layouts, the errors, the thread rules and how to
//! build and link.

// The ABI takes and hands out raw pointers; every unsafe block states why it is sound.
#![allow(unsafe_code)]
#![allow(non_camel_case_types)]

mod alloc;
mod rows;

use ::tlpm_client::{CallError, Client, ConnectError, ErrorCode, report};
use rows::{Kind, Layout};
use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::AssertUnwindSafe;
use std::time::Duration;
use tlpm_core::Geometry;
use tlpm_core::ops::Options;
use tlpm_core::ops::{Kernel, Scratch};

/// Success.
pub const TLPM_OK: c_int = 0;
/// A NULL pointer, a bad length or an unusable name.
pub const TLPM_ERR_INVALID_ARGUMENT: c_int = -1;
/// A geometry file missing or invalid (the message names the key).
pub const TLPM_ERR_GEOMETRY: c_int = -2;
/// No server serves the service (or it cannot be opened by this process).
pub const TLPM_ERR_NO_SERVER: c_int = -3;
/// The server went away during the call.
pub const TLPM_ERR_SERVER_GONE: c_int = -4;
/// No answer within the client's timeout.
pub const TLPM_ERR_TIMEOUT: c_int = -5;
/// The server refused the request.
pub const TLPM_ERR_REFUSED: c_int = -6;
/// The server's geometry or protocol does not match.
pub const TLPM_ERR_MISMATCH: c_int = -7;
/// A Rust panic caught at the boundary (a bug).
pub const TLPM_ERR_INTERNAL: c_int = -8;

/// The largest `n` any call takes (`TLPM_MAX_ROWS` in the header); beyond it a call fails with
/// `TLPM_ERR_INVALID_ARGUMENT` (the arrays' sizes would overflow on 32-bit lengths of a row).
pub const MAX_ROWS: usize = 1 << 32;

/// Rows per chunk of an in-process call: a thread's scratch holds at most this many rows, so a
/// thread allocates only until it has made a call of this many rows (`TLPM_LOCAL_CHUNK_ROWS`).
pub const LOCAL_CHUNK_ROWS: usize = 256;

/// Rows below which an in-process IK call uses the per-pose code instead of the batch kernel.
const SMALL_ROWS: usize = 8;

/// A geometry: the model of one robot (opaque to C).
pub struct tlpm_geometry {
    g: Geometry,
}

/// A connection to a `tlpm-server` (opaque to C). It is bound to the thread that connected it.
pub struct tlpm_client {
    client: Client,
    thread: std::thread::ThreadId,
}

/// Options of `tlpm_client_connect_with`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct tlpm_client_options {
    /// Longest wait for an answer, in seconds (0: the default, 10 s).
    pub timeout_s: f64,
}

/// A failure: its code and the message `tlpm_last_error` gives.
struct Fail {
    code: c_int,
    msg: String,
}

impl Fail {
    fn new(code: c_int, msg: impl Into<String>) -> Fail {
        Fail { code, msg: msg.into() }
    }

    fn arg(msg: impl Into<String>) -> Fail {
        Fail::new(TLPM_ERR_INVALID_ARGUMENT, msg)
    }
}

impl From<CallError> for Fail {
    fn from(e: CallError) -> Fail {
        let code = match &e {
            CallError::ServerGone => TLPM_ERR_SERVER_GONE,
            CallError::Timeout => TLPM_ERR_TIMEOUT,
            CallError::TooLarge(_) | CallError::BadInput { .. } => TLPM_ERR_INVALID_ARGUMENT,
            CallError::Refused(ErrorCode::GeometryMismatch | ErrorCode::BadVersion | ErrorCode::BadMagic) => {
                TLPM_ERR_MISMATCH
            }
            CallError::Refused(_) => TLPM_ERR_REFUSED,
            CallError::Protocol(_) => TLPM_ERR_MISMATCH,
            _ => TLPM_ERR_SERVER_GONE,
        };
        Fail::new(code, report(&e))
    }
}

impl From<ConnectError> for Fail {
    fn from(e: ConnectError) -> Fail {
        let code = match &e {
            ConnectError::BadName(_) => TLPM_ERR_INVALID_ARGUMENT,
            ConnectError::Incompatible { .. } | ConnectError::ProtocolVersion { .. } | ConnectError::BadInfo { .. } => {
                TLPM_ERR_MISMATCH
            }
            _ => TLPM_ERR_NO_SERVER,
        };
        Fail::new(code, report(&e))
    }
}

thread_local! {
    /// The message of this thread's last failure.
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
    /// This thread's scratch for in-process calls (at most [`LOCAL_CHUNK_ROWS`] rows).
    static LOCAL: RefCell<LocalScratch> = RefCell::new(LocalScratch::default());
}

fn set_last_error(msg: &str) {
    let c = CString::new(msg.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|l| *l.borrow_mut() = c);
}

/// Runs `f`, turning its failure into its code (and the thread's last message) and a panic into
/// [`TLPM_ERR_INTERNAL`]: no panic unwinds into C.
fn guard(f: impl FnOnce() -> Result<(), Fail>) -> c_int {
    match std::panic::catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => TLPM_OK,
        Ok(Err(fail)) => {
            set_last_error(&fail.msg);
            fail.code
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            set_last_error(&format!("internal error (a Rust panic caught at the C boundary): {what}"));
            TLPM_ERR_INTERNAL
        }
    }
}

/// The message of the calling thread's last failure (an empty string if none yet). The
/// pointer stays valid until this thread's next failing call.
#[unsafe(no_mangle)]
pub extern "C" fn tlpm_last_error() -> *const c_char {
    LAST_ERROR.with(|l| l.borrow().as_ptr())
}

/// The library's version, `"MAJOR.MINOR.PATCH"` (a static string).
#[unsafe(no_mangle)]
pub extern "C" fn tlpm_version() -> *const c_char {
    static VERSION: &CStr = match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
        Ok(v) => v,
        Err(_) => c"0.0.0",
    };
    VERSION.as_ptr()
}

/// Panics inside the boundary's guard, so that a test sees `TLPM_ERR_INTERNAL` and its message
/// (the path every other call takes if a bug panics). Returns `TLPM_ERR_INTERNAL`.
#[unsafe(no_mangle)]
pub extern "C" fn tlpm_internal_test_panic() -> c_int {
    guard(|| panic!("tlpm_internal_test_panic was called"))
}

/// `*out = value`, or an argument error if `out` is NULL.
fn put<T>(out: *mut *mut T, value: Box<T>) -> Result<(), Fail> {
    if out.is_null() {
        return Err(Fail::arg("the output pointer is NULL"));
    }
    // SAFETY: `out` is non-NULL and, by the API's contract, points to a writable `T *`.
    unsafe { *out = Box::into_raw(value) };
    Ok(())
}

/// A UTF-8 string argument.
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string that outlives the call.
unsafe fn str_arg<'a>(p: *const c_char, what: &str) -> Result<&'a str, Fail> {
    if p.is_null() {
        return Err(Fail::arg(format!("{what} is NULL")));
    }
    // SAFETY: non-NULL and NUL-terminated by the caller's contract.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str().map_err(|_| Fail::arg(format!("{what} is not UTF-8")))
}

/// The embedded default geometry (the robot of `docs/model.md`), in `*out`; free it with
/// `tlpm_geometry_free`.
///
/// # Safety
/// `out` is NULL or points to a writable `tlpm_geometry *`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn tlpm_geometry_default(out: *mut *mut tlpm_geometry) -> c_int {
    guard(|| put(out, Box::new(tlpm_geometry { g: Geometry::default() })))
}

/// The geometry of the TOML file at `toml_path` (the keys of `docs/cli.md`), in `*out`.
///
/// # Safety
/// `toml_path` is NULL or a NUL-terminated string; `out` is NULL or points to a writable
/// `tlpm_geometry *`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn tlpm_geometry_load(toml_path: *const c_char, out: *mut *mut tlpm_geometry) -> c_int {
    guard(|| {
        if out.is_null() {
            return Err(Fail::arg("the output pointer is NULL"));
        }
        // SAFETY: the caller's contract.
        let path = unsafe { str_arg(toml_path, "the geometry path") }?;
        let g = Geometry::from_toml_file(std::path::Path::new(path))
            .map_err(|e| Fail::new(TLPM_ERR_GEOMETRY, format!("{path}: {e}")))?;
        put(out, Box::new(tlpm_geometry { g }))
    })
}

/// Frees a geometry (NULL is a no-op).
///
/// # Safety
/// `g` is NULL or a geometry from this library not yet freed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn tlpm_geometry_free(g: *mut tlpm_geometry) {
    if !g.is_null() {
        // SAFETY: `g` came from `Box::into_raw` in this library and is freed once.
        drop(unsafe { Box::from_raw(g) });
    }
}

/// The geometry's fingerprint (the value a server checks requests against), in `*out`.
///
/// # Safety
/// `g` is NULL or a live geometry; `out` is NULL or points to a writable `uint64_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn tlpm_geometry_fingerprint(g: *const tlpm_geometry, out: *mut u64) -> c_int {
    guard(|| {
        // SAFETY: NULL or a live geometry, by the caller's contract.
        let g = unsafe { g.as_ref() }.ok_or_else(|| Fail::arg("the geometry is NULL"))?;
        if out.is_null() {
            return Err(Fail::arg("the output pointer is NULL"));
        }
        // SAFETY: non-NULL and writable by the caller's contract.
        unsafe { *out = g.g.fingerprint() };
        Ok(())
    })
}

/// Connects to the `tlpm-server` on `service` (default options), in `*out`.
///
/// # Safety
/// `service` is NULL or a NUL-terminated string; `out` is NULL or points to a writable
/// `tlpm_client *`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn tlpm_client_connect(service: *const c_char, out: *mut *mut tlpm_client) -> c_int {
    // SAFETY: the same contract.
    unsafe { tlpm_client_connect_with(service, std::ptr::null(), out) }
}

/// [`tlpm_client_connect`] with `options` (NULL: the defaults).
///
/// # Safety
/// As [`tlpm_client_connect`]; `options` is NULL or points to a `tlpm_client_options`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn tlpm_client_connect_with(
    service: *const c_char,
    options: *const tlpm_client_options,
    out: *mut *mut tlpm_client,
) -> c_int {
    guard(|| {
        if out.is_null() {
            return Err(Fail::arg("the output pointer is NULL"));
        }
        // SAFETY: the caller's contract.
        let name = unsafe { str_arg(service, "the service name") }?;
        // SAFETY: NULL or a valid options struct, by the caller's contract.
        let opts = unsafe { options.as_ref() }.copied();
        let timeout = match opts.map(|o| o.timeout_s) {
            Some(t) if !(0.0..=1e9).contains(&t) => {
                return Err(Fail::arg(format!("timeout_s = {t}: not a number of seconds in [0, 1e9]")));
            }
            Some(t) if t > 0.0 => Some(Duration::from_secs_f64(t)),
            _ => None,
        };
        let mut client = Client::connect(name)?;
        if let Some(t) = timeout {
            client.timeout = t;
        }
        put(out, Box::new(tlpm_client { client, thread: std::thread::current().id() }))
    })
}

/// Closes a connection (NULL is a no-op). Call it on the thread that connected.
///
/// # Safety
/// `c` is NULL or a client from this library not yet freed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn tlpm_client_free(c: *mut tlpm_client) {
    if !c.is_null() {
        // SAFETY: `c` came from `Box::into_raw` in this library and is freed once.
        let c = unsafe { Box::from_raw(c) };
        if c.thread != std::thread::current().id() {
            // The iceoryx2 ports are bound to the connecting thread: leaking the connection is
            // safe, dropping it here is not (the server cleans up after the process).
            std::mem::forget(c);
        }
    }
}

/// The geometry the client's server serves, as a new geometry in `*out` (free it with
/// `tlpm_geometry_free`): computing in process on it gives exactly the server's answers.
///
/// # Safety
/// `c` is NULL or a live client; `out` is NULL or points to a writable `tlpm_geometry *`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn tlpm_client_geometry(c: *mut tlpm_client, out: *mut *mut tlpm_geometry) -> c_int {
    guard(|| {
        // SAFETY: NULL or a live client, by the caller's contract.
        let c = unsafe { client_arg(c) }?;
        put(out, Box::new(tlpm_geometry { g: c.client.geometry().clone() }))
    })
}

/// The client, if `c` is non-NULL and this is its thread.
///
/// # Safety
/// `c` is NULL or a live client not used by another thread during the call.
unsafe fn client_arg<'a>(c: *mut tlpm_client) -> Result<&'a mut tlpm_client, Fail> {
    // SAFETY: NULL or a live, unshared client, by the caller's contract.
    let c = unsafe { c.as_mut() }.ok_or_else(|| Fail::arg("the client is NULL"))?;
    if c.thread != std::thread::current().id() {
        return Err(Fail::arg("a tlpm_client is used on the thread that connected it only (see docs/c.md)"));
    }
    Ok(c)
}

/// One thread's buffers for in-process calls.
#[derive(Default)]
struct LocalScratch {
    input: Vec<f64>,
    out: Vec<f64>,
    scratch: Scratch,
}

/// Runs `n` rows of `layout` in process on `g`, in chunks of [`LOCAL_CHUNK_ROWS`] rows on this
/// thread.
fn run_local(g: &Geometry, opts: &Options, layout: &Layout<'_>, n: usize) -> Result<(), Fail> {
    // Below a register's width of rows the per-pose code is cheaper than the batch kernel,
    // and gives the same bits.
    if n < SMALL_ROWS && layout.ik_per_pose(g, n) {
        return Ok(());
    }
    let kernel = layout.kernel();
    LOCAL.with(|cell| {
        let mut s = cell.borrow_mut();
        let LocalScratch { input, out, scratch } = &mut *s;
        for r0 in (0..n).step_by(LOCAL_CHUNK_ROWS) {
            let r1 = (r0 + LOCAL_CHUNK_ROWS).min(n);
            let m = r1 - r0;
            input.resize(kernel.input_cols() * m, 0.0);
            out.resize(kernel.output_len(m), 0.0);
            layout.fill(r0, r1, input);
            kernel.run_split_with(g, opts, m, input, out, scratch, usize::MAX, &tlpm_core::ops::Serial);
            layout.read(r0, r1, out);
        }
    });
    Ok(())
}

/// Runs `n` rows of `layout` through the client's server (chunks of at most `MAX_BATCH` rows,
/// two in flight, filled and read in shared memory).
fn run_client(c: &mut tlpm_client, opts: &Options, layout: &Layout<'_>, n: usize) -> Result<(), Fail> {
    let op = ::tlpm_client::Op::of(layout.kernel());
    ::tlpm_client::run_rows(
        &mut c.client,
        op,
        opts,
        n,
        |r0, r1, buf| layout.fill(r0, r1, buf),
        |r0, r1, resp| layout.read(r0, r1, resp),
    )?;
    Ok(())
}

/// Where an op runs.
enum Target {
    Local(*const tlpm_geometry),
    Client(*mut tlpm_client),
}

/// Checks the arguments of an op of `n` rows and runs it.
///
/// # Safety
/// Every pointer of `layout` is NULL or points to its documented number of values for `n`
/// rows; the target is NULL or live.
unsafe fn run(
    target: Target,
    opts: impl FnOnce() -> Result<Options, Fail>,
    n: usize,
    layout: impl FnOnce() -> Result<Layout<'static>, Fail>,
) -> c_int {
    guard(|| {
        if n > MAX_ROWS {
            return Err(Fail::arg(format!("n = {n} is above the limit of {MAX_ROWS} rows")));
        }
        match target {
            Target::Local(g) => {
                // SAFETY: NULL or a live geometry, by the caller's contract.
                let g = unsafe { g.as_ref() }.ok_or_else(|| Fail::arg("the geometry is NULL"))?;
                let opts = opts()?;
                let layout = layout()?;
                run_local(&g.g, &opts, &layout, n)
            }
            Target::Client(c) => {
                // SAFETY: NULL or a live client, by the caller's contract.
                let c = unsafe { client_arg(c) }?;
                let opts = opts()?;
                let layout = layout()?;
                run_client(c, &opts, &layout, n)
            }
        }
    })
}

macro_rules! op_pair {
    (
        $(#[$doc:meta])*
        $local:ident, $remote:ident, $kind:ident,
        ($($in:ident),*), ($($out:ident : $t:ty),*)
    ) => {
        $(#[$doc])*
        ///
        /// # Safety
        /// `g` is NULL or a live geometry; each array is NULL or holds its documented number
        /// of values for `n` rows (`docs/c.md`), the outputs writable and not overlapping
        /// the inputs.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $local(g: *const tlpm_geometry, $($in: *const f64,)* n: usize, $($out: $t),*) -> c_int {
            // SAFETY: the caller's contract, checked for NULLs and `n` by `Layout::new`.
            unsafe { run(Target::Local(g), || Ok(Options::NONE), n, || Layout::new(Kind::$kind, n, &[$($in),*], &[$($out as *mut u8),*])) }
        }

        $(#[$doc])*
        /// Through the client's server (the same arguments as the in-process call).
        ///
        /// # Safety
        /// `c` is NULL or a live client used on its own thread; the arrays as for the
        /// in-process call.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $remote(c: *mut tlpm_client, $($in: *const f64,)* n: usize, $($out: $t),*) -> c_int {
            // SAFETY: the caller's contract, checked for NULLs and `n` by `Layout::new`.
            unsafe { run(Target::Client(c), || Ok(Options::NONE), n, || Layout::new(Kind::$kind, n, &[$($in),*], &[$($out as *mut u8),*])) }
        }
    };
}

op_pair!(
    /// Inverse kinematics: `poses` n×7 (x, y, z in mm; qw, qx, qy, qz) → `l` n×3 (mm), `phi`
    /// n×3 (rad), `status` n (`TLPM_STATUS_*` bits).
    tlpm_ik, tlpm_client_ik, Ik, (poses), (l: *mut f64, phi: *mut f64, status: *mut u32)
);

/// The options of `modes`: NULL for the geometry's own working modes, else three ints, each 1
/// or -1.
///
/// # Safety
/// `modes` is NULL or points to 3 readable ints.
unsafe fn modes_options(modes: *const c_int) -> Result<Options, Fail> {
    if modes.is_null() {
        return Ok(Options::NONE);
    }
    // SAFETY: 3 ints, by the caller's contract.
    let m = unsafe { std::slice::from_raw_parts(modes, 3) };
    let three: [i8; 3] = std::array::from_fn(|i| if m[i] == 1 || m[i] == -1 { m[i] as i8 } else { 0 });
    Options::with_modes(three).map_err(|_| {
        Fail::arg(format!("modes must be three working modes, each 1 or -1, got [{}, {}, {}]", m[0], m[1], m[2]))
    })
}

/// IK with working modes, in process and through a client: one body for both.
macro_rules! ik_modes_pair {
    ($($(#[$doc:meta])* $name:ident($t:ident: $ty:ty) => $variant:ident;)*) => {$(
        $(#[$doc])*
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            $t: $ty,
            poses: *const f64,
            n: usize,
            modes: *const c_int,
            l: *mut f64,
            phi: *mut f64,
            status: *mut u32,
        ) -> c_int {
            // SAFETY: the caller's contract, checked for NULLs and `n` by `Layout::new`.
            unsafe {
                run(
                    Target::$variant($t),
                    || modes_options(modes),
                    n,
                    || Layout::new(Kind::Ik, n, &[poses], &[l as *mut u8, phi as *mut u8, status as *mut u8]),
                )
            }
        }
    )*};
}

ik_modes_pair! {
    /// Inverse kinematics with other working modes than the geometry's: `modes` points to
    /// three ints, each 1 or -1 (limb i's IK branch σ_i), or is NULL for the geometry's own.
    /// The rest as [`tlpm_ik`]. A mode other than ±1 is `TLPM_ERR_INVALID_ARGUMENT`.
    ///
    /// # Safety
    /// As [`tlpm_ik`]; `modes` is NULL or points to 3 ints.
    tlpm_ik_modes(g: *const tlpm_geometry) => Local;
    /// [`tlpm_ik_modes`] through the client's server (the modes travel in the request).
    ///
    /// # Safety
    /// As [`tlpm_client_ik`]; `modes` is NULL or points to 3 ints.
    tlpm_client_ik_modes(c: *mut tlpm_client) => Client;
}

op_pair!(
    /// Every assembly mode: `inputs` n×6 (l1..3 mm, phi1..3 rad) → `poses` n×16×7 (slot `s` of
    /// row `r` at `(16 r + s) × 7`; slots 0–7 on the up branch, 8–15 on the down branch),
    /// `slot_status` n×16 (`TLPM_STATUS_NO_ASSEMBLY` marks an empty slot), `status` n.
    tlpm_fk_all, tlpm_client_fk_all, FkAll, (inputs), (poses: *mut f64, slot_status: *mut u32, status: *mut u32)
);

op_pair!(
    /// Tracking FK: `inputs` n×6 and one hint pose per row, `hints` n×7 → the assembly mode
    /// nearest each hint, `poses` n×7, and `status` n.
    tlpm_fk_track, tlpm_client_fk_track, FkTrack, (inputs, hints), (poses: *mut f64, status: *mut u32)
);

op_pair!(
    /// Jacobians: `poses` n×7 → `jacobian` n×41 per row: `J` (6×6, row-major: input rates →
    /// twist), then `det_jdir`, `det_d`, `det_b`, `cond_jdir`, `cond_orient`
    /// (`TLPM_JACOBIAN_*` offsets), and `status` n.
    tlpm_jacobian, tlpm_client_jacobian, Jacobian, (poses), (jacobian: *mut f64, status: *mut u32)
);

op_pair!(
    /// Interference check: `poses` n×7 → `check` n×17 per row: `θ1` ×3, `θ2` ×3 (rad), `Dz`
    /// ×3, `Ds` ×3, `Dzs` ×3 (mm), `angle_ok`, `distance_ok` (1.0 or 0.0; `TLPM_CHECK_*`
    /// offsets), and `status` n.
    tlpm_check, tlpm_client_check, Check, (poses), (check: *mut f64, status: *mut u32)
);

/// The kernel of each [`Kind`].
impl Kind {
    fn kernel(self) -> Kernel {
        match self {
            Kind::Ik => Kernel::Ik,
            Kind::FkAll => Kernel::FkAll,
            Kind::FkTrack => Kernel::FkTrack,
            Kind::Jacobian => Kernel::Jacobian,
            Kind::Check => Kernel::Check,
        }
    }
}
