//! # tlpm-server
//!
//! Placeholder for the zero-copy iceoryx2 request-response server that will host
//! `tlpm-core` for one geometry (issue 3). Nothing is served yet: `tlpm --service` reports
//! that no server answers, with exit code 2.
