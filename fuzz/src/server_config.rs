//! The server config parser: bytes as a `server.toml` → `ServerConfig::from_toml` →
//! `validate`, and every error rendered (its line and column come from the parser's span).
//! Asserted: no panic; a config that validates survives a TOML round trip unchanged (what the
//! server would write back as its effective configuration reads as the same configuration).

use engine_server::ops::config::ServerConfig;

pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let config = match ServerConfig::from_toml(text, "fuzz.toml") {
        Ok(config) => config,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    if let Err(e) = config.validate() {
        let _ = e.to_string();
        return;
    }
    let written = toml::to_string(&config).expect("a valid config serialises");
    let back = ServerConfig::from_toml(&written, "written.toml")
        .unwrap_or_else(|e| panic!("a written config does not parse: {e}\n{written}"));
    assert_eq!(
        back, config,
        "the config changed in a round trip:\n{written}"
    );
}
