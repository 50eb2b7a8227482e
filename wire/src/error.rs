//! The error both sides wrap around an iceoryx2 failure.

use std::sync::Arc;

/// An iceoryx2 call that failed: which step, and iceoryx2's own error as the
/// [`source`](std::error::Error::source).
#[derive(Clone, Debug)]
pub struct IpcError {
    /// The step that failed (`"create node"`, `"loan"`, …).
    pub what: &'static str,
    source: Arc<dyn std::error::Error + Send + Sync>,
}

impl IpcError {
    /// Wraps iceoryx2's error `e` of step `what`.
    pub fn new(what: &'static str, e: impl std::error::Error + Send + Sync + 'static) -> IpcError {
        IpcError { what, source: Arc::new(e) }
    }

    /// A closure for `map_err`.
    pub fn of<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl FnOnce(E) -> IpcError {
        move |e| IpcError::new(what, e)
    }
}

impl std::fmt::Display for IpcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "iceoryx2: {}", self.what)
    }
}

impl std::error::Error for IpcError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&*self.source)
    }
}
