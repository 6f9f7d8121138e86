//! The glTF document: container detection (GLB or JSON), the `gltf` crate's validation (which
//! its accessors rely on to not panic), buffer resolution (GLB BIN chunk, base64 `data:` URIs,
//! external files relative to the glTF file) with every buffer checked against its declared
//! length, and the digest of every byte read. Reads files only where a caller names one.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use gltf::buffer::Source;
use sha2::{Digest as _, Sha256};

use super::glb;
use crate::error::MapError;

/// A parsed and validated glTF document with every buffer resolved, for loaders that read more
/// of a file than [`MapData`](crate::MapData) holds (the client's render loader: materials,
/// images, vertex attributes). Buffers are bounds-checked against their declared `byteLength`.
#[derive(Debug)]
pub struct GltfFile {
    /// Names the file in errors.
    pub source: String,
    pub document: gltf::Document,
    /// `buffers[i]` holds at least `document.buffers()[i].length()` bytes.
    pub buffers: Vec<Vec<u8>>,
    /// SHA-256 of the file bytes and any external buffers, as in
    /// [`MapData::digest`](crate::MapData::digest).
    pub digest: [u8; 32],
    base: Option<PathBuf>,
}

impl GltfFile {
    /// The bytes a URI reference names: a base64 `data:` URI, or (for files opened with
    /// [`open_gltf_file`]) a relative path resolved against the file's directory.
    pub fn read_uri(&self, uri: &str) -> Result<Vec<u8>, String> {
        if uri.starts_with("data:") {
            return decode_data_uri(uri).map_err(|p| format!("data: uri is invalid: {p}"));
        }
        let base = self.base.as_deref().ok_or_else(|| {
            format!("uri '{uri}' names an external file, which cannot be resolved when loading from bytes")
        })?;
        let relative = external_path(uri).map_err(|p| format!("uri '{uri}' {p}"))?;
        std::fs::read(base.join(relative))
            .map_err(|e| format!("uri '{uri}' could not be read: {e}"))
    }
}

/// Parses and validates a glTF (GLB, or JSON with data: URIs) from memory and resolves its
/// buffers, with the same checks as [`load_map_bytes`](crate::load_map_bytes).
pub fn open_gltf_bytes(source: &str, bytes: &[u8]) -> Result<GltfFile, MapError> {
    open(source, bytes, None)
}

/// Reads a glTF file and resolves its buffers (external ones relative to its directory).
pub fn open_gltf_file(path: &Path) -> Result<GltfFile, MapError> {
    let file = GltfPath::read(path)?;
    open(&file.name, &file.bytes, Some(file.base))
}

/// The scene a loader walks: the document's default scene, else its first; `None` when the
/// document defines no scenes.
pub fn default_scene(doc: &gltf::Document) -> Option<gltf::Scene<'_>> {
    doc.default_scene().or_else(|| doc.scenes().next())
}

/// Where an image's encoded bytes are: a buffer view with its MIME type, or a URI. An image
/// without a `mimeType` beside its `bufferView`, or with neither a `bufferView` nor a `uri`, is
/// an error (the `gltf` crate's validation lets both through and its `Image::source` panics on
/// them).
pub fn image_source<'d>(
    doc: &'d gltf::Document,
    image: &gltf::Image<'d>,
) -> Result<gltf::image::Source<'d>, String> {
    let json = doc
        .as_json()
        .images
        .get(image.index())
        .ok_or("it does not exist")?;
    match (&json.buffer_view, &json.uri, &json.mime_type) {
        (Some(_), _, None) => Err("it has a bufferView but no mimeType".to_owned()),
        (None, None, _) => Err("it has neither a bufferView nor a uri".to_owned()),
        _ => Ok(image.source()),
    }
}

/// A glTF file read from disk: its name for errors, its bytes, and the directory its external
/// buffers and images are relative to.
pub(crate) struct GltfPath<'p> {
    pub name: String,
    pub bytes: Vec<u8>,
    pub base: &'p Path,
}

impl<'p> GltfPath<'p> {
    pub(crate) fn read(path: &'p Path) -> Result<Self, MapError> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|error| MapError::Io {
            file: name.clone(),
            error,
        })?;
        let base = path.parent().unwrap_or_else(|| Path::new(""));
        Ok(Self { name, bytes, base })
    }
}

fn open(file: &str, bytes: &[u8], base: Option<&Path>) -> Result<GltfFile, MapError> {
    let parsed = parse(file, bytes, base)?;
    Ok(GltfFile {
        source: file.to_owned(),
        document: parsed.document,
        buffers: parsed.buffers.into_iter().map(Cow::into_owned).collect(),
        digest: parsed.digest,
        base: base.map(Path::to_path_buf),
    })
}

/// A parsed document, its resolved buffers (borrowed from the file bytes where they are the
/// GLB BIN chunk) and the digest of everything read.
pub(crate) struct Parsed<'a> {
    pub document: gltf::Document,
    pub buffers: Vec<Cow<'a, [u8]>>,
    pub digest: [u8; 32],
}

pub(crate) fn parse<'a>(
    file: &str,
    bytes: &'a [u8],
    base: Option<&Path>,
) -> Result<Parsed<'a>, MapError> {
    let (json, bin) = if glb::is_glb(bytes) {
        let g = glb::split(file, bytes)?;
        (g.json, g.bin)
    } else if let Some(json) = json_text(bytes) {
        (json, None)
    } else {
        return Err(MapError::NotGltf {
            file: file.to_owned(),
            reason: "neither binary glTF (no 'glTF' magic) nor JSON glTF (does not start with \
                     '{')"
                .to_owned(),
        });
    };
    let root: gltf::json::Root = match serde_json::from_slice(json) {
        Ok(root) => root,
        // A glTF 1.0 file fails the 2.0 schema with a message about maps and sequences: say
        // what it is instead.
        Err(error) => {
            return Err(other_version(json).map_or_else(
                || MapError::Json {
                    file: file.to_owned(),
                    error,
                },
                |version| MapError::UnsupportedVersion {
                    file: file.to_owned(),
                    version,
                },
            ));
        }
    };
    if !root.asset.version.starts_with("2.") && root.asset.version != "2" {
        return Err(MapError::UnsupportedVersion {
            file: file.to_owned(),
            version: root.asset.version.clone(),
        });
    }
    validate(file, &root)?;
    let document = gltf::Document::from_json_without_validation(root);
    let mut hasher = Sha256::new();
    hasher.update(bytes);
    let buffers = resolve_buffers(file, &document, bin, base, &mut hasher)?;
    let digest: [u8; 32] = hasher.finalize().into();
    Ok(Parsed {
        document,
        buffers,
        digest,
    })
}

/// The glTF version of a document that is not glTF 2.0, when it says or shows it: its
/// `asset.version` if that is not 2.x, else "1.0" when its top-level collections are objects
/// keyed by name (glTF 1.0's layout; 2.0 has arrays). `None` for anything else.
fn other_version(json: &[u8]) -> Option<String> {
    let value: serde_json::Value = serde_json::from_slice(json).ok()?;
    let doc = value.as_object()?;
    if let Some(v) = doc
        .get("asset")
        .and_then(|a| a.get("version"))
        .and_then(serde_json::Value::as_str)
    {
        return (!(v.starts_with("2.") || v == "2")).then(|| v.to_owned());
    }
    let keyed = ["meshes", "nodes", "accessors", "buffers", "scenes"]
        .iter()
        .any(|k| doc.get(*k).is_some_and(serde_json::Value::is_object));
    keyed.then(|| "1.0".to_owned())
}

/// The JSON text when `bytes` look like a JSON object (an optional UTF-8 BOM is dropped).
fn json_text(bytes: &[u8]) -> Option<&[u8]> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace())?;
    (*first == b'{').then_some(bytes)
}

/// The `gltf` crate's validation (dangling indices, invalid enums, missing required fields), which
/// its accessors rely on to not panic. Missing `min`/`max` on POSITION accessors is tolerated:
/// the spec requires them but the loader does not use them and exporters often omit them.
fn validate(file: &str, root: &gltf::json::Root) -> Result<(), MapError> {
    use gltf::json::validation::{Checked, Error, Validate as _};
    // gltf-json 1.4.1's primitive validation indexes `accessors` with the POSITION index
    // unchecked, so a dangling POSITION index must be caught before it runs.
    let positions = Checked::Valid(gltf::json::mesh::Semantic::Positions);
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(acc) = prim.attributes.get(&positions)
                && acc.value() >= root.accessors.len()
            {
                return Err(MapError::Invalid {
                    file: file.to_owned(),
                    problems: format!(
                        "meshes[{m}].primitives[{p}].attributes[\"POSITION\"]: accessor {} does \
                         not exist ({} accessors)",
                        acc.value(),
                        root.accessors.len()
                    ),
                });
            }
        }
    }
    let mut problems = Vec::new();
    // gltf-json 1.4.1 validates neither an animation channel's target path (a misspelt path
    // panics in `Channel::target().property()`) nor its node index (`target().node()`).
    for (a, anim) in root.animations.iter().enumerate() {
        for (c, ch) in anim.channels.iter().enumerate() {
            let at = format!("animations[{a}].channels[{c}].target");
            if matches!(ch.target.path, Checked::Invalid) {
                problems.push(format!(
                    "{at}.path: not one of translation, rotation, scale, weights"
                ));
            }
            if ch.target.node.value() >= root.nodes.len() {
                problems.push(format!(
                    "{at}.node: node {} does not exist ({} nodes)",
                    ch.target.node.value(),
                    root.nodes.len()
                ));
            }
        }
    }
    root.validate(root, gltf::json::Path::new, &mut |path, err| {
        let path = path();
        let p = path.as_str();
        let bounds = p.ends_with("[\"POSITION\"].min") || p.ends_with("[\"POSITION\"].max");
        if !(bounds && err == Error::Missing) {
            problems.push(format!("{p}: {err}"));
        }
    });
    if problems.is_empty() {
        return Ok(());
    }
    let extra = problems.len().saturating_sub(8);
    problems.truncate(8);
    if extra > 0 {
        problems.push(format!("and {extra} more"));
    }
    Err(MapError::Invalid {
        file: file.to_owned(),
        problems: problems.join("; "),
    })
}

fn resolve_buffers<'a>(
    file: &str,
    doc: &gltf::Document,
    bin: Option<&'a [u8]>,
    base: Option<&Path>,
    hasher: &mut Sha256,
) -> Result<Vec<Cow<'a, [u8]>>, MapError> {
    let mut out = Vec::new();
    for buffer in doc.buffers() {
        let index = buffer.index();
        let fail = |problem: String| MapError::Buffer {
            file: file.to_owned(),
            index,
            problem,
        };
        let data: Cow<'a, [u8]> = match buffer.source() {
            Source::Bin => {
                Cow::Borrowed(bin.ok_or_else(|| {
                    fail("has no uri and the file has no GLB BIN chunk".to_owned())
                })?)
            }
            Source::Uri(uri) if uri.starts_with("data:") => Cow::Owned(
                decode_data_uri(uri).map_err(|p| fail(format!("data: uri is invalid: {p}")))?,
            ),
            Source::Uri(uri) => {
                let base = base.ok_or_else(|| {
                    fail(format!(
                        "uri '{uri}' names an external file, which cannot be resolved when \
                         loading from bytes (use load_map_file, a GLB BIN chunk or a data: URI)"
                    ))
                })?;
                let relative = external_path(uri).map_err(|p| fail(format!("uri '{uri}' {p}")))?;
                let bytes =
                    std::fs::read(base.join(relative)).map_err(|error| MapError::BufferRead {
                        file: file.to_owned(),
                        index,
                        uri: uri.to_owned(),
                        error,
                    })?;
                hasher.update(&bytes);
                Cow::Owned(bytes)
            }
        };
        if data.len() < buffer.length() {
            return Err(fail(format!(
                "holds {} bytes but declares byteLength {}",
                data.len(),
                buffer.length()
            )));
        }
        out.push(data);
    }
    Ok(out)
}

/// `data:[<media type>];base64,<payload>`.
fn decode_data_uri(uri: &str) -> Result<Vec<u8>, String> {
    let rest = &uri["data:".len()..];
    let (header, payload) = rest
        .split_once(',')
        .ok_or("it has no ',' before the payload")?;
    if !header.ends_with(";base64") {
        return Err("only base64 data URIs are supported".to_owned());
    }
    base64::engine::general_purpose::STANDARD
        .decode(payload)
        .map_err(|e| e.to_string())
}

/// A relative file path from a URI reference: percent-decoded; schemes and absolute paths are
/// refused.
fn external_path(uri: &str) -> Result<PathBuf, String> {
    if let Some((scheme, _)) = uri.split_once(':') {
        let is_scheme = scheme.len() > 1
            && scheme.starts_with(|c: char| c.is_ascii_alphabetic())
            && scheme
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c));
        if is_scheme {
            return Err(format!("uses the unsupported URI scheme '{scheme}'"));
        }
    }
    if uri.is_empty() {
        return Err("is empty".to_owned());
    }
    let mut bytes = Vec::with_capacity(uri.len());
    let raw = uri.as_bytes();
    let mut i = 0;
    while i < raw.len() {
        if raw[i] == b'%' {
            let hex = raw
                .get(i + 1..i + 3)
                .and_then(|h| std::str::from_utf8(h).ok());
            let byte = hex.and_then(|h| u8::from_str_radix(h, 16).ok());
            bytes.push(byte.ok_or("has a bad percent escape")?);
            i += 3;
        } else {
            bytes.push(raw[i]);
            i += 1;
        }
    }
    let decoded = String::from_utf8(bytes).map_err(|_| "is not UTF-8 once decoded")?;
    if decoded.starts_with('/') || decoded.starts_with('\\') {
        return Err("is an absolute path; buffer URIs must be relative to the glTF file".into());
    }
    Ok(PathBuf::from(decoded))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_uris_decode() {
        assert_eq!(
            decode_data_uri("data:application/octet-stream;base64,AQID"),
            Ok(vec![1, 2, 3])
        );
        assert_eq!(decode_data_uri("data:;base64,"), Ok(vec![]));
        assert!(decode_data_uri("data:text/plain,hello").is_err());
        assert!(decode_data_uri("data:;base64,@@@").is_err());
        assert!(decode_data_uri("data:nothing").is_err());
    }

    #[test]
    fn external_paths_are_relative_and_percent_decoded() {
        assert_eq!(external_path("a%20b.bin"), Ok(PathBuf::from("a b.bin")));
        assert_eq!(external_path("sub/x.bin"), Ok(PathBuf::from("sub/x.bin")));
        assert!(external_path("http://example.com/x.bin").is_err());
        assert!(external_path("file:x.bin").is_err());
        assert!(external_path("/etc/x.bin").is_err());
        assert!(external_path("bad%2").is_err());
        assert!(external_path("").is_err());
    }

    #[test]
    fn images_without_a_usable_source_are_errors_not_panics() {
        let images = [
            (
                r#"{"bufferView":0}"#,
                Err("it has a bufferView but no mimeType"),
            ),
            ("{}", Err("it has neither a bufferView nor a uri")),
            (r#"{"bufferView":0,"mimeType":"image/png"}"#, Ok(())),
            (r#"{"uri":"a.png"}"#, Ok(())),
        ];
        for (json_image, expected) in images {
            let json = format!(
                r#"{{"asset":{{"version":"2.0"}},"buffers":[{{"byteLength":4}}],
                "bufferViews":[{{"buffer":0,"byteLength":4}}],"images":[{json_image}]}}"#
            );
            let root: gltf::json::Root = serde_json::from_str(&json).expect("json");
            validate("i.gltf", &root).expect("the gltf crate accepts it");
            let doc = gltf::Document::from_json_without_validation(root);
            let image = doc.images().next().expect("image");
            let got = image_source(&doc, &image).map(|_| ());
            assert_eq!(got, expected.map_err(str::to_owned), "{json_image}");
        }
    }

    #[test]
    fn json_detection_skips_bom_and_whitespace() {
        assert!(json_text(b"\xEF\xBB\xBF  {}").is_some());
        assert!(json_text(b"\n{").is_some());
        assert!(json_text(b"[1]").is_none());
        assert!(json_text(b"").is_none());
    }
}
