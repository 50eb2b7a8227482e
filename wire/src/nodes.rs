//! iceoryx2 node bookkeeping that both sides need.

use iceoryx2::prelude::*;

/// Removes the resources of dead iceoryx2 nodes (killed servers and clients); returns how many
/// were removed. The server calls it at start and every second, clients when they wait.
pub fn cleanup_dead_nodes() -> usize {
    let mut removed = 0;
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            removed += 1;
        }
        CallbackProgression::Continue
    });
    removed
}

/// Quiets iceoryx2's own logging to `level` unless the user chose one (`IOX2_LOG_LEVEL`).
pub fn quiet_ipc_log(level: LogLevel) {
    if std::env::var_os("IOX2_LOG_LEVEL").is_none() {
        set_log_level(level);
    }
}
