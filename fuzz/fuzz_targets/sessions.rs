#![no_main]
// The daemon core on any datagram: no panic, and no reply larger than the request before a
// session exists (a fresh daemon each input, so none exists).
use std::{net::SocketAddr, path::Path, time::Instant};

use flexsim::serve::daemon::{DaemonConfig, Sessions};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../aircraft");
    let mut sessions = Sessions::new(DaemonConfig::new(dir));
    let from = SocketAddr::from(([127, 0, 0, 1], 4000));
    if let Some(reply) = sessions.handle(Instant::now(), from, data) {
        assert!(reply.len() <= data.len(), "{} bytes answered with {}", data.len(), reply.len());
    }
});
