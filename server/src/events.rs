//! The server's event ports: the listener that clients notify after sending a request, and
//! the notifier that wakes exactly the client that asked.

use crate::params::{ServerError, ServerParams, ipc};
use iceoryx2::prelude::*;
use std::collections::HashMap;
use tlpm_wire::names::{request_event_name, wake_listener_name, wake_service_name};

/// The server's two event ports: the listener clients notify after sending a request, and the
/// notifier that wakes the client who asked.
pub(crate) struct Events {
    pub(crate) listener: iceoryx2::port::listener::Listener<ipc::Service>,
    pub(crate) notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl Events {
    pub(crate) fn open(node: &Node<ipc::Service>, params: &ServerParams) -> Result<Events, ServerError> {
        let service_of = |name: String| ServiceName::new(&name).map_err(ipc("service name"));
        // Room for every client plus transient ones (a client that is reconnecting).
        let ports = params.max_clients + 4;
        let requests = node
            .service_builder(&service_of(request_event_name(&params.service))?)
            .event()
            .max_listeners(2)
            .max_notifiers(ports)
            .max_nodes(ports + 2)
            .open_or_create()
            .map_err(ipc("open or create the request event service"))?;
        let wake = node
            .service_builder(&service_of(wake_service_name(&params.service))?)
            .event()
            .max_listeners(ports)
            .max_notifiers(2)
            .max_nodes(ports + 2)
            .open_or_create()
            .map_err(ipc("open or create the wake-up event service"))?;
        Ok(Events {
            listener: requests.listener_builder().create().map_err(ipc("create request listener"))?,
            notifier: wake.notifier_builder().create().map_err(ipc("create wake-up notifier"))?,
        })
    }
}

/// Wakes exactly the client that asked: `wake_id` → the key of its listener, found once by the
/// listener's port name and cached (the key goes stale when the client goes; then it is looked
/// up again, and the whole cache is dropped with every cleanup).
#[derive(Default)]
pub(crate) struct Wake {
    keys: HashMap<u64, iceoryx2::port::notifier::ListenerKey>,
}

impl Wake {
    pub(crate) fn notify(&mut self, notifier: &iceoryx2::port::notifier::Notifier<ipc::Service>, wake_id: u64) {
        if let Some(key) = self.keys.get(&wake_id) {
            if notifier.notify_single_listener(key).is_ok() {
                return;
            }
            self.keys.remove(&wake_id);
        }
        let Ok(wanted) = PortName::new(&wake_listener_name(wake_id)) else { return };
        let mut found = None;
        notifier.for_each_listener(|monofier, details| {
            if details.listener_name == wanted {
                let _ = monofier.notify();
                found = Some(monofier.listener_key());
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        if let Some(key) = found {
            self.keys.insert(wake_id, key);
        }
    }

    /// How many wake ids have a cached key.
    pub(crate) fn len(&self) -> usize {
        self.keys.len()
    }

    pub(crate) fn forget_all(&mut self) {
        self.keys.clear();
    }
}

#[cfg(test)]
mod wake_tests {
    use super::*;
    use tlpm_wire::names::wake_listener_name;

    /// `Wake::notify` reaches the listener named after the wake id and no other, keeps working
    /// from its cache, and ignores an id nobody listens on.
    #[test]
    fn wake_notifies_exactly_the_addressed_listener() {
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let name = format!("tlpm-test-wake-{}", std::process::id());
        let svc = node.service_builder(&name.as_str().try_into().unwrap()).event().open_or_create().unwrap();
        let listener =
            |id: u64| svc.listener_builder().name(&PortName::new(&wake_listener_name(id)).unwrap()).create().unwrap();
        let (a, b) = (listener(0xa), listener(0xb));
        let notifier = svc.notifier_builder().create().unwrap();
        let count = |l: &iceoryx2::port::listener::Listener<ipc::Service>| {
            let mut n = 0;
            l.try_wait(|_| n += 1).unwrap();
            n
        };
        let mut wake = Wake::default();
        wake.notify(&notifier, 0xa);
        assert_eq!((count(&a), count(&b)), (1, 0));
        wake.notify(&notifier, 0xb);
        wake.notify(&notifier, 0xb);
        assert_eq!((count(&a), count(&b)), (0, 1));
        assert_eq!(wake.keys.len(), 2);
        wake.notify(&notifier, 0xc);
        assert_eq!((count(&a), count(&b)), (0, 0));
        drop(a);
        wake.notify(&notifier, 0xa);
        assert!(!wake.keys.contains_key(&0xa), "a gone listener's key is dropped");
        assert_eq!(count(&b), 0);
    }
}
