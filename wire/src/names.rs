//! Service names and the iceoryx2 names derived from them.
//!
//! A tlpm service called `name` is the request-response service `tlpm/<name>`, with two event
//! services beside it: `tlpm/<name>/requests` (clients notify the server) and
//! `tlpm/<name>/wake` (the server notifies the one client that asked).

/// Longest service name.
pub const MAX_SERVICE_NAME: usize = 64;

/// Which rule a service name breaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NameRule {
    /// Empty, or longer than [`MAX_SERVICE_NAME`].
    Length,
    /// A character other than ASCII letters, digits, `_`, `-` and `.`.
    Character(char),
    /// Starts with `-` or `.`.
    Start,
}

/// A refused service name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NameError {
    /// The name as given.
    pub name: String,
    /// The rule it breaks.
    pub rule: NameRule,
}

impl std::fmt::Display for NameError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = self.name.escape_debug();
        match self.rule {
            NameRule::Length => write!(f, "`{name}`: a service name has 1 to {MAX_SERVICE_NAME} characters"),
            NameRule::Character(c) => write!(
                f,
                "`{name}`: `{}` is not allowed in a service name (letters, digits, _, - and . only)",
                c.escape_debug()
            ),
            NameRule::Start => write!(f, "`{name}`: a service name starts with a letter, a digit or _"),
        }
    }
}

impl std::error::Error for NameError {}

/// Checks a tlpm service name: 1 to [`MAX_SERVICE_NAME`] ASCII letters, digits, `_`, `-` and
/// `.`, starting with a letter, digit or `_`. (iceoryx2 itself accepts far more, including `/`
/// and control characters, which would let a name reach into another service's namespace
/// `tlpm/<name>/…` or garble logs.)
///
/// ```
/// use tlpm_wire::names::{check_service_name, NameRule};
/// assert!(check_service_name("robot-1").is_ok());
/// assert_eq!(check_service_name("a/b").unwrap_err().rule, NameRule::Character('/'));
/// ```
pub fn check_service_name(name: &str) -> Result<(), NameError> {
    let refuse = |rule| Err(NameError { name: name.to_string(), rule });
    if name.is_empty() || name.len() > MAX_SERVICE_NAME {
        return refuse(NameRule::Length);
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))) {
        return refuse(NameRule::Character(c));
    }
    if name.starts_with(['-', '.']) {
        return refuse(NameRule::Start);
    }
    Ok(())
}

/// The iceoryx2 node name of the server of `name` (so that tools and tests can find it).
pub fn server_node_name(name: &str) -> String {
    format!("tlpm-server/{name}")
}

/// The iceoryx2 node name of a client of `name`.
pub fn client_node_name(name: &str) -> String {
    format!("tlpm-client/{name}")
}

/// The iceoryx2 service name of a tlpm service called `name`.
pub fn service_name(name: &str) -> String {
    format!("tlpm/{name}")
}

/// The event service on which clients tell the server that a request is waiting
/// (`tlpm/<name>/requests`; the server listens, clients notify).
pub fn request_event_name(name: &str) -> String {
    format!("tlpm/{name}/requests")
}

/// The event service on which the server wakes the client that asked (`tlpm/<name>/wake`; the
/// server notifies one listener per response, each client listens on its own port).
pub fn wake_service_name(name: &str) -> String {
    format!("tlpm/{name}/wake")
}

/// The listener port name of the client whose header carries `wake_id`.
pub fn wake_listener_name(wake_id: u64) -> String {
    format!("tlpm-client-{wake_id:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_are_checked() {
        for ok in ["tlpm", "robot-1", "a.b_c", "_x", &"x".repeat(64)] {
            assert!(check_service_name(ok).is_ok(), "{ok}");
        }
        for bad in ["", "a/b", "../x", "-x", ".x", "a b", "a\nb", "é", &"x".repeat(65)] {
            assert!(check_service_name(bad).is_err(), "{bad:?}");
        }
        assert_eq!(check_service_name("-x").unwrap_err().rule, NameRule::Start);
        assert_eq!(check_service_name("").unwrap_err().rule, NameRule::Length);
    }
}
