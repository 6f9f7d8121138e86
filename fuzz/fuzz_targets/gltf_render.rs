//! Fuzz target `gltf_render`; what it feeds and asserts: `engine_fuzz::gltf_render`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::gltf_render::run(data));
