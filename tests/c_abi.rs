//! The C ABI and the C++ header, through the C and C++ programs that `c/CMakeLists.txt` builds
//! (with gcc/g++, warnings as errors): every case of the repository's vector sets in process and
//! through a real server, bit for bit equal to the Rust client; bad input and the panic path;
//! the thread rules; no allocation per call after a warm-up; a server killed with SIGKILL seen
//! within a second, and a reconnect; the installed package used by an outside CMake project
//! and through pkg-config; the C++ controller. The build runs once per test binary, through
//! cmake (which runs cargo) in the target directory, with a time limit.

mod common;
use common::*;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tlpm_client::{Client, Connection};
use tlpm_core::Geometry;
use tlpm_core::conn::Local;
use tlpm_core::ops::Kernel;
use tlpm_core::ops::view::{CheckOut, FkAllOut, FkTrackOut, IkOut, JacobianOut};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Cargo's target directory (the parent of this test's scratch directory).
fn target_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).parent().unwrap().to_path_buf()
}

/// Runs `cmd` (at most `secs` seconds); panics with its output unless it succeeds.
fn must(cmd: Command, secs: u64) -> String {
    let shown = format!("{cmd:?}");
    let o = run_for(cmd, "", Duration::from_secs(secs));
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{shown} failed ({:?}):\n{out}\n{err}", o.status);
    out.into_owned()
}

/// The CMake build directory of `c/`, built once (the Rust library in the test build's
/// profile: the dependencies are already compiled).
fn c_build() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let _exclusive = exclusive();
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("c-build");
        let mut configure = Command::new("cmake");
        configure
            .arg("-S")
            .arg(repo().join("c"))
            .arg("-B")
            .arg(&dir)
            .arg("-DTLPM_CARGO_PROFILE=dev")
            // The selection of `cargo test --workspace`: the same features, nothing rebuilt.
            .arg("-DTLPM_CARGO_SELECT=--workspace;--lib;--bins;--tests")
            .arg(format!("-DTLPM_CARGO_TARGET_DIR={}", target_dir().display()));
        must(configure, 120);
        let mut build = Command::new("cmake");
        build.arg("--build").arg(&dir).arg("-j2");
        must(build, 900);
        dir
    })
}

fn c_bin(name: &str) -> Command {
    Command::new(c_build().join(name))
}

/// `rows` row-major rows of `cols` values as little-endian bytes.
fn le(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn le32(values: &[u32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// SoA columns of `n` row-major rows of `cols` values.
fn soa(rows: &[f64], n: usize, cols: usize) -> Vec<f64> {
    (0..cols).flat_map(|c| (0..n).map(move |r| rows[r * cols + c])).collect()
}

/// The bytes the C program writes for `kernel` on `n` rows: its double arrays, row-major, then
/// its uint32 arrays, from the Rust answer `out` (service layout).
fn c_bytes(kernel: Kernel, n: usize, out: &[f64]) -> Vec<u8> {
    let st = |s: &[f64]| s.iter().map(|&v| v as u32).collect::<Vec<u32>>();
    match kernel {
        Kernel::Ik => {
            let v = IkOut::new(out, n);
            let l: Vec<f64> = (0..n).flat_map(|r| v.l.map(|c| c[r])).collect();
            let phi: Vec<f64> = (0..n).flat_map(|r| v.phi.map(|c| c[r])).collect();
            [le(&l), le(&phi), le32(&st(v.status))].concat()
        }
        Kernel::FkAll => {
            let v = FkAllOut::new(out, n);
            let poses: Vec<f64> = (0..16 * n).flat_map(|k| v.pose.row(k)).collect();
            [le(&poses), le32(&st(v.slot_status)), le32(&st(v.status))].concat()
        }
        Kernel::FkTrack => {
            let v = FkTrackOut::new(out, n);
            let poses: Vec<f64> = (0..n).flat_map(|r| v.pose.row(r)).collect();
            [le(&poses), le32(&st(v.status))].concat()
        }
        Kernel::Jacobian => {
            let v = JacobianOut::new(out, n);
            let rows: Vec<f64> = (0..n).flat_map(|r| v.row(r)).collect();
            [le(&rows), le32(&st(v.status))].concat()
        }
        Kernel::Check => {
            let v = CheckOut::new(out, n);
            let rows: Vec<f64> =
                (0..n).flat_map(|r| v.measures(r).into_iter().chain([v.angle_ok[r], v.distance_ok[r]])).collect();
            [le(&rows), le32(&st(v.status))].concat()
        }
    }
}

/// The row-major inputs of each op for vector set `set`: the poses of its IK, Jacobian and
/// check cases, the inputs of its FK cases, and for tracking FK the IK inputs of the IK cases'
/// poses with the poses as hints.
fn vector_inputs(set: &str, g: &Geometry) -> Vec<(Kernel, &'static str, usize, Vec<f64>)> {
    let dir = vectors_dir(set);
    let cases = |file: &str| {
        let v = tlpm::cli::verify::read_vectors(&dir.join(file)).unwrap();
        v["cases"].as_array().unwrap().clone()
    };
    let num = |v: &serde_json::Value| match v {
        serde_json::Value::String(s) => s.parse().unwrap_or(f64::NAN),
        _ => v.as_f64().unwrap_or(f64::NAN),
    };
    let nums = |v: &serde_json::Value| v.as_array().unwrap().iter().map(num).collect::<Vec<f64>>();
    let poses = |file: &str| cases(file).iter().flat_map(|c| nums(&c["pose"])).collect::<Vec<f64>>();
    let ik = poses("ik.json");
    let fk: Vec<f64> = cases("fk.json").iter().flat_map(|c| [nums(&c["l"]), nums(&c["phi"])].concat()).collect();
    // Tracking FK: IK inputs of the IK cases' poses (NaN rows included), the poses as hints.
    let n_ik = ik.len() / 7;
    let mut out = vec![0.0; Kernel::Ik.output_len(n_ik)];
    Local::new(g.clone()).run(Kernel::Ik, n_ik, &soa(&ik, n_ik, 7), &mut out).unwrap();
    let v = IkOut::new(&out, n_ik);
    let track: Vec<f64> = (0..n_ik).flat_map(|r| v.inputs(r)).chain(ik.iter().copied()).collect::<Vec<f64>>();
    vec![
        (Kernel::Ik, "ik", 7, ik),
        (Kernel::FkAll, "fk_all", 6, fk),
        (Kernel::FkTrack, "fk_track", 13, track),
        (Kernel::Jacobian, "jacobian", 7, poses("jacobian.json")),
        (Kernel::Check, "check", 7, poses("interference.json")),
    ]
}

/// Every case of the three vector sets through the C API, in process (shared and static
/// library) and through a real server: the bytes equal the Rust client's answers exactly.
#[test]
fn c_calls_equal_the_rust_client_bit_for_bit_on_every_vector_case() {
    // (The build first: it takes the same lock, alone.)
    c_build();
    let _shared = shared();
    let tmp = tempdir("c-vectors");
    // "framed": the perlimb set's geometry and inputs with world and tool frames (small ones,
    // so that its poses stay mostly in reach as TCP poses in the world frame).
    for label in ["default", "alt", "perlimb", "framed"] {
        let (set, toml) = if label == "framed" {
            let toml = vector_geometry("perlimb", &tmp);
            let mut text = std::fs::read_to_string(&toml).unwrap();
            text.push_str(
                "\n[frame]\nbase_in_world = { position = [3.0, -2.0, 5.0], orientation = [0.9998476951563913, 0.01323063517584849, -0.009261444623093943, 0.006615317587924245] }\n\
                 tool = { position = [1.5, 0.5, 4.0], orientation = [0.9999619230641713, 0.0, 0.0, 0.008726535498373935] }\n",
            );
            let framed = tmp.join("framed.toml");
            std::fs::write(&framed, text).unwrap();
            ("perlimb", framed)
        } else {
            (label, vector_geometry(label, &tmp))
        };
        let g = Geometry::from_toml_file(&toml).unwrap();
        let service = unique(&format!("c-vectors-{label}"));
        let _server = Server::start(&service, Some(&toml));
        let mut client = Client::connect(&service).unwrap();
        let dir = tmp.join(label);
        std::fs::create_dir_all(&dir).unwrap();
        let inputs = vector_inputs(set, &g);
        let mut want = Vec::new();
        for (kernel, name, cols, rows) in &inputs {
            // Tracking FK's file holds the inputs (n × 6), then the hints (n × 7).
            let n = rows.len() / cols;
            std::fs::write(dir.join(format!("{name}.in")), le(rows)).unwrap();
            let input = if *kernel == Kernel::FkTrack {
                [soa(&rows[..6 * n], n, 6), soa(&rows[6 * n..], n, 7)].concat()
            } else {
                soa(rows, n, *cols)
            };
            let mut out = vec![0.0; kernel.output_len(n)];
            client.run(*kernel, n, &input, &mut out).unwrap();
            assert!(n > 0, "{label} {name}: no cases");
            want.push((*name, n, c_bytes(*kernel, n, &out)));
        }
        let mut vectors = c_bin("tlpm_test_vectors");
        vectors.arg(&toml).arg(&service).arg(&dir);
        must(vectors, 60);
        for (name, n, bytes) in &want {
            for side in ["local", "client"] {
                let got = std::fs::read(dir.join(format!("{name}.{side}"))).unwrap();
                assert_eq!(got.len(), bytes.len(), "{label} {name} {side}: length");
                let first = got.iter().zip(bytes).position(|(a, b)| a != b);
                assert_eq!(
                    first, None,
                    "{label} {name} ({n} rows) {side}: differs from the Rust client at byte {first:?}"
                );
            }
        }
        // The static library gives the same bytes in process.
        let mut stat = c_bin("tlpm_test_vectors_static");
        stat.arg(&toml).arg("-").arg(&dir);
        must(stat, 60);
        for (name, _, bytes) in &want {
            assert_eq!(&std::fs::read(dir.join(format!("{name}.local"))).unwrap(), bytes, "{label} {name} static");
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

/// Bad input gets its code and message (with and without a server), the panic path is caught,
/// the header compiles as C11 and C++17 with warnings as errors, the thread rules hold, and the
/// C++ wrapper gives the C API's bits (built with and without exceptions).
#[test]
fn c_errors_thread_rules_and_the_cpp_header() {
    // (The build first: it takes the same lock, alone.)
    c_build();
    let _shared = shared();
    must(c_bin("tlpm_header_c"), 30);
    let out = must(c_bin("tlpm_test_errors"), 30);
    assert!(out.contains("checks passed"), "{out}");
    let service = unique("c-errors");
    let _server = Server::start(&service, None);
    let mut with = c_bin("tlpm_test_errors");
    with.arg(&service);
    assert!(must(with, 30).contains("(with a server)"));
    for bin in ["tlpm_test_cpp", "tlpm_test_cpp_exceptions"] {
        let mut cpp = c_bin(bin);
        cpp.arg(&service);
        assert!(must(cpp, 30).contains("cpp: ok (with a server)"), "{bin}");
    }
}

/// After a warm-up, 10 000 calls (IK at 1–16 rows, with tracking FK and Jacobians between)
/// reach no malloc, in process and through a client.
#[test]
fn c_calls_allocate_nothing_after_a_warm_up() {
    // (The build first: it takes the same lock.)
    c_build();
    let _exclusive = exclusive();
    let service = unique("c-alloc");
    let _server = Server::start(&service, None);
    let mut alloc = c_bin("tlpm_test_alloc");
    alloc.arg(&service);
    let out = must(alloc, 60);
    assert!(out.contains("in process 0, through the client 0"), "{out}");
}

fn wall_us() -> u128 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_micros()
}

/// A C client calling back to back sees `TLPM_ERR_SERVER_GONE` within a second of the server's
/// SIGKILL, and connects again once a new server is up.
#[test]
fn c_client_reports_a_killed_server_within_a_second_and_reconnects() {
    // (The build first: it takes the same lock.)
    c_build();
    let _exclusive = exclusive();
    let service = unique("c-gone");
    let mut server = Server::start(&service, None);
    let mut child = c_bin("tlpm_test_gone").arg(&service).stdout(Stdio::piped()).spawn().unwrap();
    let pid = child.id();
    let guard = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs(60));
        let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
    });
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "connected");
    std::thread::sleep(Duration::from_millis(300));
    let killed = wall_us();
    server.kill9();
    let gone = lines.next().unwrap().unwrap();
    let parts: Vec<&str> = gone.splitn(4, ' ').collect();
    assert_eq!(parts[..2], ["gone", "-4"], "{gone}");
    let after = parts[2].parse::<u128>().unwrap().saturating_sub(killed);
    assert!(after < 1_000_000, "TLPM_ERR_SERVER_GONE {after} µs after the kill");
    let t0 = Instant::now();
    let _again = Server::start(&service, None);
    assert_eq!(lines.next().unwrap().unwrap(), "reconnected", "after {:?}", t0.elapsed());
    assert!(child.wait().unwrap().success());
    drop(guard);
}

/// `cmake --install` gives a package that an outside CMake project finds (`tlpm::tlpm`, shared
/// and static) and that pkg-config describes; the programs built from it run.
#[test]
fn the_installed_package_serves_an_outside_cmake_project_and_pkg_config() {
    // (The build first: it takes the same lock, alone.)
    c_build();
    let _shared = shared();
    let prefix = Path::new(env!("CARGO_TARGET_TMPDIR")).join("c-install");
    let _ = std::fs::remove_dir_all(&prefix);
    let mut install = Command::new("cmake");
    install.arg("--install").arg(c_build()).arg("--prefix").arg(&prefix);
    must(install, 60);
    for f in ["include/tlpm.h", "include/tlpm.hpp", "lib/libtlpm_c.so", "lib/libtlpm_c.a"] {
        assert!(prefix.join(f).is_file(), "{f} not installed");
    }
    assert!(prefix.join("lib/cmake/tlpm/tlpmConfig.cmake").is_file() && prefix.join("lib/pkgconfig/tlpm.pc").is_file());
    let build = Path::new(env!("CARGO_TARGET_TMPDIR")).join("c-consumer");
    let _ = std::fs::remove_dir_all(&build);
    let mut configure = Command::new("cmake");
    configure
        .arg("-S")
        .arg(repo().join("c/examples/consumer"))
        .arg("-B")
        .arg(&build)
        .arg(format!("-DCMAKE_PREFIX_PATH={}", prefix.display()));
    must(configure, 120);
    let mut make = Command::new("cmake");
    make.arg("--build").arg(&build);
    must(make, 300);
    for exe in ["consumer", "consumer_static"] {
        let mut run = Command::new(build.join(exe));
        run.env("LD_LIBRARY_PATH", prefix.join("lib"));
        assert!(must(run, 30).contains("home l = (0, 0, 0) mm, status 0"), "{exe}");
    }
    // pkg-config: compile and link the header test against the installed library.
    let pc = |args: &[&str]| {
        let mut cmd = Command::new("pkg-config");
        cmd.args(args).arg("tlpm").env("PKG_CONFIG_PATH", prefix.join("lib/pkgconfig"));
        must(cmd, 30).split_whitespace().map(String::from).collect::<Vec<String>>()
    };
    let exe = build.join("header_pkgconfig");
    let mut cc = Command::new("cc");
    cc.args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic"])
        .arg(repo().join("c/tests/header_c.c"))
        .args(pc(&["--cflags"]))
        .arg("-o")
        .arg(&exe)
        .args(pc(&["--libs"]));
    must(cc, 120);
    let mut run = Command::new(&exe);
    run.env("LD_LIBRARY_PATH", prefix.join("lib"));
    assert!(must(run, 30).contains("header ok"));
}

/// The C++ controller runs its loop through a server: every cycle answered, the summary
/// printed.
#[test]
fn the_cpp_controller_runs_against_a_server() {
    // (The build first: it takes the same lock, alone.)
    c_build();
    let _shared = shared();
    let service = unique("c-controller");
    let _server = Server::start(&service, None);
    let mut ctl = c_bin("tlpm_controller");
    ctl.args(["--service", &service, "--rate-hz", "500", "--seconds", "0.5"]);
    let out = must(ctl, 30);
    assert!(out.contains("250 cycles at 500 Hz") && out.contains("deadlines missed"), "{out}");
}

/// The header declares exactly the functions the library exports (the header is written by
/// hand: a function added on one side only fails here).
#[test]
fn the_header_declares_exactly_the_exported_functions() {
    // (The build first: it takes the same lock, alone.)
    c_build();
    let _shared = shared();
    let header = std::fs::read_to_string(repo().join("c/include/tlpm.h")).unwrap();
    // Every identifier `tlpm_…` directly followed by `(`.
    let mut declared: Vec<String> = header
        .match_indices("tlpm_")
        .filter_map(|(i, _)| {
            let rest = &header[i..];
            let end = rest.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(rest.len());
            rest[end..].starts_with('(').then(|| rest[..end].to_string())
        })
        .collect();
    declared.sort();
    declared.dedup();
    let mut nm = Command::new("nm");
    nm.args(["-D", "--defined-only"]).arg(target_dir().join("debug/libtlpm_c.so"));
    let mut exported: Vec<String> = must(nm, 30)
        .lines()
        .filter_map(|l| l.split_whitespace().collect::<Vec<_>>().get(2..3).map(|s| s[0].to_string()))
        .filter(|s| s.starts_with("tlpm_"))
        .collect();
    exported.sort();
    assert_eq!(declared, exported);
    assert!(exported.len() >= 20, "{exported:?}");
}
