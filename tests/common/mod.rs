//! Helpers shared by the process-level tests: running `tlpm-server` and `tlpm`.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// `tests/vectors/<set>`: the public reference vectors kept in the repository.
pub fn vectors_dir(set: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/vectors").join(set)
}

pub fn unique(name: &str) -> String {
    format!("test-{}-{name}", std::process::id())
}

/// A running `tlpm-server`, killed on drop.
pub struct Server {
    /// The server process.
    pub child: Child,
}

impl Server {
    pub fn start(service: &str, geometry: Option<&std::path::Path>) -> Server {
        Server::start_with(service, geometry, &[])
    }

    pub fn start_with(service: &str, geometry: Option<&std::path::Path>, extra: &[&str]) -> Server {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_tlpm-server"));
        cmd.args(["--service", service, "--stats-secs", "0"]).args(extra);
        if let Some(g) = geometry {
            cmd.arg("--geometry").arg(g);
        }
        Server { child: spawn_ready(cmd, &format!("tlpm-server on {service}")) }
    }

    /// A server started with `extra` flags whose log lines (standard error, `RUST_LOG=info`)
    /// arrive on the returned channel.
    pub fn start_logged(service: &str, extra: &[&str]) -> (Server, mpsc::Receiver<String>) {
        let mut child = Command::new(env!("CARGO_BIN_EXE_tlpm-server"))
            .args(["--service", service])
            .args(extra)
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (stdout, stderr) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
        let (ready_tx, ready_rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if line.starts_with("ready") {
                    let _ = ready_tx.send(());
                }
            }
        });
        let (log_tx, log_rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = log_tx.send(line);
            }
        });
        if ready_rx.recv_timeout(Duration::from_secs(20)).is_err() {
            let _ = child.kill();
            panic!("tlpm-server on {service} did not print its ready line");
        }
        (Server { child }, log_rx)
    }

    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Sends SIGTERM and waits (at most 10 s, else the test fails) for the exit code.
    pub fn terminate(&mut self) -> Option<i32> {
        let pid = self.child.id().to_string();
        assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s.code();
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "server did not stop");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Spawns `cmd` (standard error discarded) and waits, at most 20 s, for its `ready` line.
fn spawn_ready(mut cmd: Command, what: &str) -> Child {
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.starts_with("ready") {
                let _ = tx.send(());
            }
        }
    });
    if rx.recv_timeout(Duration::from_secs(20)).is_err() {
        let _ = child.kill();
        panic!("{what} did not print its ready line");
    }
    child
}

/// A free TCP port on 127.0.0.1 (bound and released: another process could take it first,
/// which the loopback-only tests accept).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A running `tlpm-gateway` listening on 127.0.0.1, killed on drop (it is a [`Server`] for
/// killing and stopping).
pub struct Gateway {
    /// The process (`kill9`, `terminate`).
    pub process: Server,
    /// Its endpoint, `tcp/127.0.0.1:PORT`.
    pub endpoint: String,
}

impl Gateway {
    /// A gateway for `service` on a free loopback port, with `extra` flags.
    pub fn start(service: &str, extra: &[&str]) -> Gateway {
        Gateway::start_on(service, &format!("tcp/127.0.0.1:{}", free_port()), extra)
    }

    /// A gateway for `service` listening on `endpoint`.
    pub fn start_on(service: &str, endpoint: &str, extra: &[&str]) -> Gateway {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_tlpm-gateway"));
        cmd.args(["--service", service, "--listen", endpoint]).args(extra);
        let child = spawn_ready(cmd, &format!("tlpm-gateway for {service}"));
        Gateway { process: Server { child }, endpoint: endpoint.to_string() }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill9();
    }
}

/// Runs `cmd` with `stdin`, killing it if it takes more than 60 s (a watchdog against hangs).
/// Standard input is fed from a thread: the batch commands stream, so they write while they
/// read; a command that exits before reading its input (exit 2, say) leaves a broken pipe,
/// which is ignored.
pub fn run(cmd: Command, stdin: &str) -> std::process::Output {
    run_for(cmd, stdin, Duration::from_secs(60))
}

/// [`run`] with another time limit (a build, say).
pub fn run_for(mut cmd: Command, stdin: &str, limit: Duration) -> std::process::Output {
    let mut child = cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let mut pipe = child.stdin.take().unwrap();
    let input = stdin.to_string();
    let feeder = std::thread::spawn(move || {
        let _ = pipe.write_all(input.as_bytes());
    });
    let pid = child.id();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output().unwrap());
    });
    let out = rx.recv_timeout(limit).unwrap_or_else(|_| {
        let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        panic!("hung: {cmd:?}");
    });
    let _ = feeder.join();
    out
}

/// Runs `tlpm` with `stdin` (see [`run`]): exit code, standard output, standard error.
pub fn tlpm(args: &[&str], stdin: &str) -> (Option<i32>, String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tlpm"));
    cmd.args(args);
    let o = run(cmd, stdin);
    (o.status.code(), String::from_utf8_lossy(&o.stdout).into(), String::from_utf8_lossy(&o.stderr).into())
}

/// The geometry file of a vector set, as `tlpm verify DIR --print-geometry` writes it (the
/// geometry `tlpm verify` checks against, bit for bit).
pub fn vector_geometry(set: &str, dir: &std::path::Path) -> std::path::PathBuf {
    let o = Command::new(env!("CARGO_BIN_EXE_tlpm"))
        .arg("verify")
        .arg(vectors_dir(set))
        .arg("--print-geometry")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let path = dir.join(format!("{set}.toml"));
    std::fs::write(&path, o.stdout).unwrap();
    path
}

/// `tlpm verify` of a vector set with `mode` flags (`--local`, or `--service NAME`): asserts
/// that it exits 0 and that every op matches.
pub fn verify_vectors(set: &str, mode: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_tlpm")).arg("verify").arg(vectors_dir(set)).args(mode).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("4/4 ops match"),
        "{set}: {text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

pub fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(unique(name));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// One test binary's lock on the machine: tests that load it or measure timing hold it
/// alone ([`exclusive`]), every other test of the binary holds it shared ([`shared`]).
static MACHINE: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// Held by the tests that load the machine (builds, storms, many client processes, a
/// benchmark) and by the tests that measure timing (a learned rhythm, CPU use, a deadline of a
/// second): while one holds it, no other test of its binary runs. (A shared lock among the
/// timing tests alone was not enough: a learned 2 ms rhythm was lost, 1 run in 3, while
/// `tlpm bench` of another test of the same binary spun both cores.)
pub fn exclusive() -> std::sync::RwLockWriteGuard<'static, ()> {
    MACHINE.write().unwrap_or_else(|e| e.into_inner())
}

/// Held by every other test of a binary that has [`exclusive`] tests: they run together, but
/// never beside an exclusive one.
pub fn shared() -> std::sync::RwLockReadGuard<'static, ()> {
    MACHINE.read().unwrap_or_else(|e| e.into_inner())
}

/// The uid of this process (from /proc, without libc).
pub fn current_uid() -> u32 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("Uid:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// `tlpm` run as another user (uid and gid 65534, through `setpriv`), from a copy of the binary
/// in the temporary directory, which that user can reach whatever the checkout's path. The copy
/// is removed on drop.
pub struct OtherUser {
    exe: std::path::PathBuf,
}

impl OtherUser {
    /// The other user for a test that needs one: `None` only when root or `setpriv` is missing
    /// and [`prerequisite`] lets the test skip (`why` says what for).
    pub fn new(why: &str) -> Option<OtherUser> {
        let able = current_uid() == 0 && Command::new("setpriv").arg("--version").output().is_ok();
        if !prerequisite(&format!("root and `setpriv` ({why})"), able) {
            return None;
        }
        let exe = std::env::temp_dir().join(format!("tlpm-other-user-{}-{}", std::process::id(), unique("u")));
        std::fs::copy(env!("CARGO_BIN_EXE_tlpm"), &exe).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
        Some(OtherUser { exe })
    }

    /// Runs `tlpm args` as that user (see [`run`]: with a time limit).
    pub fn tlpm(&self, args: &[&str]) -> std::process::Output {
        let mut cmd = Command::new("setpriv");
        cmd.args(["--reuid", "65534", "--regid", "65534", "--clear-groups"]).arg(&self.exe).args(args);
        run(cmd, "")
    }
}

impl Drop for OtherUser {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.exe);
    }
}

/// Whether a test whose prerequisite `what` is missing (`present` false) may skip: only when
/// `TLPM_ALLOW_SKIP=1` is set, and then it says so on stderr; otherwise the test fails, so
/// that a suite never passes without checking (CI runs as root, with `script` and `setpriv`).
pub fn prerequisite(what: &str, present: bool) -> bool {
    if present {
        return true;
    }
    if std::env::var_os("TLPM_ALLOW_SKIP").is_some_and(|v| v == "1") {
        eprintln!("SKIPPED (TLPM_ALLOW_SKIP=1): {what}");
        return false;
    }
    panic!("missing: {what} (set TLPM_ALLOW_SKIP=1 to skip this test instead)");
}
