//! The Zenoh sessions this crate opens: explicit endpoints only, multicast and gossip scouting
//! off in every one of them, and the loopback check of the gateway's listening endpoints.

use std::net::IpAddr;
use std::path::Path;

/// The default endpoint of a gateway: TCP on the IPv4 loopback, Zenoh's usual port.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// The key expression of service `name`'s gateway queryable: `tlpm/<name>/call`.
pub fn call_key(name: &str) -> String {
    format!("tlpm/{name}/call")
}

/// A bad endpoint or configuration.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

/// How a session takes part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The gateway: a Zenoh peer that listens on its endpoints.
    Gateway,
    /// A remote caller: a Zenoh client that connects to its endpoints and listens on none.
    Caller,
}

/// A session configuration: `file` (Zenoh's JSON5 format) or Zenoh's defaults, then the role's
/// mode, `listen` and `connect` (each replacing the file's list when not empty; a caller never
/// listens), and scouting off whatever the file says: every endpoint is explicit.
pub fn session_config(
    role: Role,
    listen: &[String],
    connect: &[String],
    file: Option<&Path>,
) -> Result<zenoh::Config, ConfigError> {
    let mut c = match file {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| ConfigError(format!("{}: {e}", p.display())))?,
        None => zenoh::Config::default(),
    };
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value).map_err(|e| ConfigError(format!("zenoh configuration {key} = {value}: {e}")))
    };
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    let mode = match role {
        Role::Gateway => "peer",
        Role::Caller => "client",
    };
    set(&mut c, "mode", format!("\"{mode}\""))?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    // Large batches (a 4096-pose IK request is 229 KB, 4 Zenoh batches of 64 KB) go through
    // 2.5× faster with 16 batches queued per link instead of 2 and an 8 MiB receive buffer
    // (measured on loopback: 4096-pose echo 1.1–1.3 ms → 0.4–0.6 ms).
    if file.is_none() {
        set(&mut c, "transport/link/tx/queue/size/data", "16".into())?;
        set(&mut c, "transport/link/rx/buffer_size", (8 << 20).to_string())?;
    }
    match role {
        Role::Gateway => {
            let l =
                if listen.is_empty() && file.is_none() { vec![DEFAULT_ENDPOINT.to_string()] } else { listen.to_vec() };
            if !l.is_empty() {
                set(&mut c, "listen/endpoints", list(&l))?;
            }
            // A request is at most max_request_bytes: a larger message is dropped by Zenoh
            // before it takes memory here.
            let max = tlpm_wire::bytes::max_request_bytes().next_power_of_two();
            set(&mut c, "transport/link/rx/max_message_size", max.to_string())?;
        }
        Role::Caller => set(&mut c, "listen/endpoints", "[]".into())?,
    }
    if !connect.is_empty() {
        set(&mut c, "connect/endpoints", list(connect))?;
    }
    Ok(c)
}

/// The endpoints a configuration listens on.
pub fn listen_endpoints(c: &zenoh::Config) -> Vec<String> {
    c.get_json("listen/endpoints")
        .ok()
        .and_then(|j| serde_json::from_str::<serde_json::Value>(&j).ok())
        .map(|v| endpoint_strings(&v))
        .unwrap_or_default()
}

/// The strings of a JSON endpoint list (or of a per-mode object of lists).
fn endpoint_strings(v: &serde_json::Value) -> Vec<String> {
    match v {
        serde_json::Value::String(s) => vec![s.clone()],
        serde_json::Value::Array(a) => a.iter().flat_map(endpoint_strings).collect(),
        serde_json::Value::Object(o) => o.values().flat_map(endpoint_strings).collect(),
        _ => Vec::new(),
    }
}

/// Whether a configuration asks for user/password authentication.
pub fn has_user_password(c: &zenoh::Config) -> bool {
    let get = |k: &str| c.get_json(k).ok().filter(|v| v != "null" && v != "\"\"");
    get("transport/auth/usrpwd/user").is_some() || get("transport/auth/usrpwd/dictionary_file").is_some()
}

/// Zenoh's error message without the source locations it appends (` at /path/file.rs:447.`).
pub fn zenoh_message(e: &dyn std::fmt::Display) -> String {
    let text = e.to_string();
    let mut out = String::new();
    for (k, part) in text.split(" at /").enumerate() {
        // After the first part, each piece starts with the rest of a path: drop up to its end.
        let rest = if k == 0 { part } else { part.split_once(". ").map_or("", |(_, r)| r) };
        out.push_str(rest);
    }
    out.trim_end().trim_end_matches(['!', '.']).to_string()
}

/// An endpoint without its metadata (after `?` or `#`).
fn address(endpoint: &str) -> &str {
    endpoint.split(['?', '#']).next().unwrap_or_default()
}

/// The socket file of a `unixsock-stream/PATH` endpoint (metadata after `?` or `#` ignored).
pub fn unix_socket_path(endpoint: &str) -> Option<&str> {
    address(endpoint).strip_prefix("unixsock-stream/").filter(|p| !p.is_empty())
}

/// Whether `endpoint` (`proto/host:port`, metadata after `?` or `#` ignored) is reachable from
/// this host only: a loopback IP address, `localhost`, or a Unix socket
/// (`unixsock-stream/PATH`, guarded by its file permissions).
pub fn is_loopback(endpoint: &str) -> bool {
    if unix_socket_path(endpoint).is_some() {
        return true;
    }
    let Some((_, host_port)) = address(endpoint).split_once('/') else { return false };
    let host = match host_port.strip_prefix('[') {
        Some(rest) => rest.split(']').next().unwrap_or_default(),
        None => host_port.rsplit_once(':').map_or(host_port, |(h, _)| h),
    };
    host.eq_ignore_ascii_case("localhost") || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// The gateway's refusal to listen beyond the loopback interface in the clear: `Ok` when every
/// listening endpoint is loopback, or the session authenticates (user/password), or
/// `insecure` is set.
pub fn check_exposure(c: &zenoh::Config, insecure: bool) -> Result<(), ConfigError> {
    let exposed: Vec<String> = listen_endpoints(c).into_iter().filter(|e| !is_loopback(e)).collect();
    if exposed.is_empty() || insecure || has_user_password(c) {
        return Ok(());
    }
    Err(ConfigError(format!(
        "refusing to listen on {} without authentication: anyone who reaches it could use the robot's \
         kinematics service. Configure Zenoh user/password authentication (transport/auth/usrpwd in --config), \
         listen on 127.0.0.1, or pass --insecure (see SECURITY.md)",
        exposed.join(", ")
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_messages_lose_their_source_paths() {
        assert_eq!(
            zenoh_message(&"Unable to connect to any of [x]!  at /root/z/orchestrator.rs:447."),
            "Unable to connect to any of [x]"
        );
        assert_eq!(zenoh_message(&"plain"), "plain");
    }

    #[test]
    fn loopback_endpoints_are_told_apart() {
        for e in [
            "tcp/127.0.0.1:7447",
            "tcp/127.3.4.5:1",
            "tcp/[::1]:7447",
            "tcp/localhost:7447",
            "tcp/[::1]:7447#iface=lo",
            "unixsock-stream//run/tlpm/gw.sock",
        ] {
            assert!(is_loopback(e), "{e}");
        }
        for e in [
            "tcp/0.0.0.0:7447",
            "tcp/[::]:7447",
            "tcp/192.168.1.10:7447",
            "tcp/robot.local:7447",
            "tcp7447",
            "",
            "unixsock-stream/",
        ] {
            assert!(!is_loopback(e), "{e}");
        }
        assert_eq!(unix_socket_path("unixsock-stream//tmp/a b.sock?x=1"), Some("/tmp/a b.sock"));
        assert_eq!(unix_socket_path("tcp/127.0.0.1:7447"), None);
    }

    #[test]
    fn every_configuration_has_scouting_off_and_explicit_endpoints() {
        let g = session_config(Role::Gateway, &[], &[], None).unwrap();
        assert_eq!(listen_endpoints(&g), vec![DEFAULT_ENDPOINT.to_string()]);
        let c = session_config(Role::Caller, &[], &["tcp/127.0.0.1:7000".into()], None).unwrap();
        assert!(listen_endpoints(&c).is_empty());
        for cfg in [&g, &c] {
            assert_eq!(cfg.get_json("scouting/multicast/enabled").unwrap(), "false");
            assert_eq!(cfg.get_json("scouting/gossip/enabled").unwrap(), "false");
        }
        assert_eq!(c.get_json("mode").unwrap(), "\"client\"");
    }

    #[test]
    fn a_public_listener_needs_authentication_or_insecure() {
        let open = session_config(Role::Gateway, &["tcp/0.0.0.0:7447".into()], &[], None).unwrap();
        let e = check_exposure(&open, false).unwrap_err();
        assert!(e.0.contains("tcp/0.0.0.0:7447") && e.0.contains("--insecure"), "{e}");
        assert!(check_exposure(&open, true).is_ok());
        let mut auth = open.clone();
        auth.insert_json5("transport/auth/usrpwd/user", "\"cell\"").unwrap();
        auth.insert_json5("transport/auth/usrpwd/password", "\"s3cret\"").unwrap();
        assert!(check_exposure(&auth, false).is_ok());
        let local = session_config(Role::Gateway, &["tcp/127.0.0.1:0".into()], &[], None).unwrap();
        assert!(check_exposure(&local, false).is_ok());
    }
}
