//! Fuzz target `sim_input`; what it feeds and asserts: `engine_fuzz::sim_input`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::sim_input::run(data));
