//! [`ChildServer`]: a private `tlpm-server` child process (for `tlpm demo`, `tlpm bench` and the
//! benchmarks), stopped on drop.

use std::io::BufRead;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Why a child server could not be started.
#[derive(Debug)]
pub enum ChildError {
    /// The executable could not be found or run.
    Spawn {
        /// The executable.
        exe: std::path::PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// It exited or printed something else before its ready line.
    NotReady {
        /// What it printed instead.
        line: String,
    },
}

impl std::fmt::Display for ChildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ChildError::Spawn { exe, source } => write!(f, "cannot start `{}`: {source}", exe.display()),
            ChildError::NotReady { line } => write!(f, "tlpm-server did not start: {line}"),
        }
    }
}

impl std::error::Error for ChildError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ChildError::Spawn { source, .. } => Some(source),
            ChildError::NotReady { .. } => None,
        }
    }
}

/// A `tlpm-server` child process on a private service, stopped (SIGTERM) on drop.
pub struct ChildServer {
    child: Child,
    /// The service it serves.
    pub service: String,
}

impl ChildServer {
    /// Starts `<this executable> serve` (the server built into `tlpm`) on the default geometry
    /// and waits for its ready line.
    pub fn start() -> Result<ChildServer, ChildError> {
        let exe = std::env::current_exe().map_err(|source| ChildError::Spawn { exe: "tlpm".into(), source })?;
        ChildServer::spawn(&exe, &["serve"], &format!("demo-{}", std::process::id()))
    }

    /// Starts `exe [prefix…] --service SERVICE --stats-secs 0` (a `tlpm-server`, or `tlpm
    /// serve`) and waits for its ready line; dropping it stops the server (SIGTERM).
    pub fn spawn(exe: &std::path::Path, prefix: &[&str], service: &str) -> Result<ChildServer, ChildError> {
        let mut child = Command::new(exe)
            .args(prefix)
            .args(["--service", service, "--stats-secs", "0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|source| ChildError::Spawn { exe: exe.to_path_buf(), source })?;
        let stdout = child.stdout.take().expect("piped");
        let mut line = String::new();
        let read = std::io::BufReader::new(stdout).read_line(&mut line);
        if read.is_err() || !line.starts_with("ready") {
            let _ = child.kill();
            let _ = child.wait();
            return Err(ChildError::NotReady { line });
        }
        Ok(ChildServer { child, service: service.to_string() })
    }

    /// The child's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for ChildServer {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
