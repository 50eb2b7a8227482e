//! A Zenoh echo for the benchmark: a queryable that answers every query with a fixed number of
//! bytes, in a session of its own on a loopback port. Against it, [`RemoteClient::call_bytes`]
//! measures what Zenoh alone costs for a request and response of a remote call's sizes, so
//! that `tlpm bench --remote` can tell the gateway's own share from the transport's.

use crate::RemoteClient;
use crate::config::{Role, call_key, session_config, zenoh_message};
use zenoh::Wait;

/// The service name of the echo's key.
pub const ECHO_SERVICE: &str = "zenoh-echo";

/// A running echo; it stops when dropped.
pub struct ZenohEcho {
    _queryable: zenoh::query::Queryable<()>,
    _session: zenoh::Session,
    /// Its endpoint, `tcp/127.0.0.1:PORT`.
    pub endpoint: String,
}

impl ZenohEcho {
    /// An echo that replies `reply_bytes` bytes, on a free loopback port.
    pub fn start(reply_bytes: usize) -> Result<ZenohEcho, String> {
        let port =
            std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map_err(|e| e.to_string())?.port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let cfg = session_config(Role::Gateway, std::slice::from_ref(&endpoint), &[], None).map_err(|e| e.0)?;
        let session = zenoh::open(cfg).wait().map_err(|e| zenoh_message(&*e))?;
        let reply = vec![1u8; reply_bytes];
        let queryable = session
            .declare_queryable(call_key(ECHO_SERVICE))
            .callback(move |q| {
                let _ = q.reply(q.key_expr().clone(), reply.clone()).wait();
            })
            .wait()
            .map_err(|e| zenoh_message(&*e))?;
        Ok(ZenohEcho { _queryable: queryable, _session: session, endpoint })
    }

    /// A caller of the echo (the remote client's session and wait, without the INFO call).
    pub fn caller(&self) -> Result<RemoteClient, String> {
        RemoteClient::open(&self.endpoint, ECHO_SERVICE, None).map_err(|e| e.to_string())
    }
}
