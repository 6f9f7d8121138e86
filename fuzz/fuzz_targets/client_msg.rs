//! Fuzz target `client_msg`; what it feeds and asserts: `engine_fuzz::client_msg`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::client_msg::run(data));
