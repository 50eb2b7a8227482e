//! Helpers shared by the process-level tests: running `tlpm-server` and `tlpm`.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub fn shared() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared")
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
        let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if line.starts_with("ready") {
                    let _ = tx.send(());
                }
            }
        });
        if rx.recv_timeout(Duration::from_secs(20)).is_err() {
            let _ = child.kill();
            panic!("tlpm-server on {service} did not print its ready line");
        }
        Server { child }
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

impl Drop for Server {
    fn drop(&mut self) {
        self.kill9();
    }
}

/// Runs `tlpm` with `stdin`, with a 60 s watchdog.
pub fn tlpm(args: &[&str], stdin: &str) -> (Option<i32>, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_tlpm"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(60) {
            child.kill().unwrap();
            panic!("tlpm {args:?} hung");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let o = child.wait_with_output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stdout).into(), String::from_utf8_lossy(&o.stderr).into())
}

/// The geometry TOML that check-vectors writes for a vector set (same text, same bits).
pub fn vector_geometry(set: &str, dir: &std::path::Path) -> std::path::PathBuf {
    let script = "import importlib.machinery, importlib.util, json, sys\n\
        l = importlib.machinery.SourceFileLoader('cv', sys.argv[1])\n\
        s = importlib.util.spec_from_loader('cv', l); m = importlib.util.module_from_spec(s); l.exec_module(m)\n\
        print(m.geometry_toml(json.load(open(sys.argv[2]))['geometry']), end='')\n";
    let o = Command::new("python3")
        .args(["-c", script])
        .arg(shared().join("tools/check-vectors"))
        .arg(shared().join("vectors").join(set).join("ik.json"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let path = dir.join(format!("{set}.toml"));
    std::fs::write(&path, o.stdout).unwrap();
    path
}

pub fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(unique(name));
    std::fs::create_dir_all(&d).unwrap();
    d
}
