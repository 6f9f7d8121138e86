//! Fuzz harnesses for every surface that reads bytes someone else wrote: the control-stream and
//! datagram decoders in both directions (with the server's and the client's sans-I/O sessions
//! behind them), the snapshot decoder and frame assembler, client inputs through the server's
//! validator into `World::step`, the server config parser, the server's checkpoint reader, demo
//! files through the client's playback, the glTF map loader and the client's glTF render loader
//! (textures included).
//!
//! Each module's `run` is one fuzz target's body (`fuzz_targets/*.rs` only call it), so a crash
//! input replays from a plain test as well as from `cargo fuzz run`. `seeds` builds the
//! committed seed corpora from real encoders (`examples/gen_corpus.rs`).
//!
//! The harnesses panic only on a broken property (an assertion here) or a panic in the code
//! under test; everything else a hostile input causes must be an error value.

pub mod checkpoint;
pub mod client_msg;
pub mod demo;
pub mod gltf_map;
pub mod gltf_render;
pub mod records;
pub mod seeds;
pub mod server_config;
pub mod server_msg;
pub mod sim_input;
pub mod snapshot;
pub mod stream;
