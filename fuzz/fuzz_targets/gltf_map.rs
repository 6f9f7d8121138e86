//! Fuzz target `gltf_map`; what it feeds and asserts: `engine_fuzz::gltf_map`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::gltf_map::run(data));
