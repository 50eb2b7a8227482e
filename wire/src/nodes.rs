//! iceoryx2 node bookkeeping that both sides need.

use iceoryx2::prelude::*;

/// Removes the resources of dead iceoryx2 nodes (killed servers and clients); returns how many
/// were removed. The server calls it at start and every second, clients when they wait.
pub fn cleanup_dead_nodes() -> usize {
    let mut removed = 0;
    let _ = Node::<ipc::Service>::list(ipc_config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            removed += 1;
        }
        CallbackProgression::Continue
    });
    removed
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
