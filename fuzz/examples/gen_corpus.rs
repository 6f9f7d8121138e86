//! Writes the seed corpora (`engine_fuzz::seeds`) to `fuzz/corpus/<target>/<seed>`, replacing
//! seeds of the same name and leaving inputs the fuzzer added alone. Run from anywhere:
//! `cargo run --manifest-path fuzz/Cargo.toml --example gen_corpus`.

use std::path::PathBuf;

fn main() -> std::io::Result<()> {
    let manifest = std::env::var_os("CARGO_MANIFEST_DIR").expect("run through cargo");
    let root = PathBuf::from(manifest).join("corpus");
    for (target, seeds) in engine_fuzz::seeds::all() {
        let dir = root.join(target);
        std::fs::create_dir_all(&dir)?;
        for (name, bytes) in seeds {
            std::fs::write(dir.join(name), &bytes)?;
            eprintln!("{target}/{name}: {} bytes", bytes.len());
        }
    }
    Ok(())
}
