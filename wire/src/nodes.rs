//! iceoryx2 node bookkeeping that both sides need.

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::os::unix::fs::MetadataExt;
use std::time::Duration;

/// How old a zero-length iceoryx2 shared-memory segment must be before
/// [`remove_unfinished_segments`] removes it. Creating a segment is `shm_open`, then
/// `ftruncate` to its size, microseconds apart; one still empty after a second was left by a
/// process killed between the two.
pub const UNFINISHED_AFTER: Duration = Duration::from_secs(1);

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";

/// Removes this user's iceoryx2 shared-memory segments that a killed process left
/// half-created: zero-length, older than [`UNFINISHED_AFTER`]. Returns how many it removed.
///
/// iceoryx2 0.10 waits forever on such a segment: opening a dynamic storage retries every
/// millisecond while the mapping size is zero, and that one branch of its retry loop never
/// checks the timeout (`iceoryx2-cal`, `dynamic_storage/posix_shared_memory.rs`, `open_impl`).
/// A client's connect and drop, a server's start and the dead-node cleanup all open such
/// storages, so each of them calls this first (docs/realtime.md has the reproduction).
pub fn remove_unfinished_segments() -> usize {
    let prefix = ipc_config().global.prefix.as_str();
    let (Ok(dir), Ok(me)) = (std::fs::read_dir(SHM_DIR), std::fs::metadata("/proc/self")) else { return 0 };
    let mut removed = 0;
    for entry in dir.flatten() {
        if !entry.file_name().to_str().is_some_and(|n| n.starts_with(prefix)) {
            continue;
        }
        let Ok(meta) = entry.metadata() else { continue };
        let old = meta.modified().ok().and_then(|m| m.elapsed().ok()).is_some_and(|age| age >= UNFINISHED_AFTER);
        if meta.len() == 0 && meta.uid() == me.uid() && old && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// What one [`cleanup_dead_nodes`] pass removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Cleaned {
    /// Half-created segments ([`remove_unfinished_segments`]).
    pub segments: usize,
    /// Dead nodes whose resources went.
    pub nodes: usize,
}

/// Removes the resources of dead iceoryx2 nodes (killed servers and clients), after the
/// segments they left half-created ([`remove_unfinished_segments`]); returns how many of each
/// were removed. The server calls it at start and every second, clients when the server they
/// wait for has died.
pub fn cleanup_dead_nodes() -> Cleaned {
    let segments = remove_unfinished_segments();
    let mut nodes = 0;
    let _ = Node::<ipc::Service>::list(ipc_config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            nodes += 1;
        }
        CallbackProgression::Continue
    });
    Cleaned { segments, nodes }
}

/// iceoryx2's global configuration, loaded once with iceoryx2's logging off: without a config
/// file iceoryx2 warns, on the first use of its configuration, that it runs on its defaults,
/// which every tlpm process does by design (no file is needed, and none is shipped). A config
/// file that iceoryx2 finds is still used. The first call leaves the level as
/// [`quiet_ipc_log`] with [`LogLevel::Error`] would.
pub fn ipc_config() -> &'static Config {
    static LOADED: std::sync::Once = std::sync::Once::new();
    LOADED.call_once(|| {
        set_log_level(LogLevel::Fatal);
        let _ = Config::global_config();
        set_log_level_from_env_or(LogLevel::Error);
    });
    Config::global_config()
}

/// Sets iceoryx2's own log level: `IOX2_LOG_LEVEL` when the user set it (any spelling
/// iceoryx2 accepts), else `level`; the configuration is loaded quietly first ([`ipc_config`]).
pub fn quiet_ipc_log(level: LogLevel) {
    let _ = ipc_config();
    set_log_level_from_env_or(level);
}

/// The process id of the live `tlpm-server` of `service`, from its iceoryx2 node (named
/// `tlpm-server/<service>`).
pub fn server_pid(service: &str) -> Option<u32> {
    let wanted = crate::names::server_node_name(service);
    let mut pid = None;
    let _ = Node::<ipc::Service>::list(ipc_config(), |state| {
        if let NodeState::<ipc::Service>::Alive(view) = state
            && view.details().as_ref().is_some_and(|d| d.name().as_str() == wanted)
        {
            pid = view.id().pid::<ipc::Service>().ok().map(|p| p.value() as u32);
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    pid
}

/// Whether process `pid` runs (exists and is not a zombie), from `/proc/PID/stat`.
pub fn process_alive(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return false };
    // The state follows the command name, which is in parentheses and may hold anything.
    let state = stat.rsplit_once(')').and_then(|(_, rest)| rest.trim_start().chars().next());
    !matches!(state, None | Some('Z' | 'X' | 'x'))
}
