#![no_main]
// Any bytes: an error, or a datagram that re-encodes to exactly those bytes; never a panic.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(d) = flexsim::serve::wire::decode(data) { assert_eq!(flexsim::serve::wire::encode(&d), data) }
});
