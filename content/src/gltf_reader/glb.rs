//! The binary glTF (GLB) container: header and chunk splitting with every length checked, so
//! truncated or hostile files give an error instead of a panic.

use crate::error::MapError;

const HEADER_LEN: usize = 12;
const CHUNK_HEADER_LEN: usize = 8;
const CHUNK_JSON: u32 = 0x4E4F_534A; // "JSON"
const CHUNK_BIN: u32 = 0x004E_4942; // "BIN\0"

/// The JSON chunk and the optional BIN chunk of a GLB file.
#[derive(Debug)]
pub(crate) struct Glb<'a> {
    pub json: &'a [u8],
    pub bin: Option<&'a [u8]>,
}

pub(crate) fn is_glb(bytes: &[u8]) -> bool {
    bytes.starts_with(b"glTF")
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

pub(crate) fn split<'a>(file: &str, bytes: &'a [u8]) -> Result<Glb<'a>, MapError> {
    let bad = |reason: String| MapError::Glb {
        file: file.to_owned(),
        reason,
    };
    if bytes.len() < HEADER_LEN {
        return Err(bad(format!(
            "file is {} bytes, shorter than the 12-byte header",
            bytes.len()
        )));
    }
    let version = u32_at(bytes, 4).unwrap_or(0);
    if version != 2 {
        return Err(bad(format!(
            "unsupported GLB version {version} (expected 2)"
        )));
    }
    let declared = u32_at(bytes, 8).unwrap_or(0) as usize;
    if declared > bytes.len() {
        return Err(bad(format!(
            "header declares {declared} bytes but the file has only {} (truncated?)",
            bytes.len()
        )));
    }
    if declared < HEADER_LEN + CHUNK_HEADER_LEN {
        return Err(bad(format!(
            "header declares {declared} bytes, too short for a JSON chunk"
        )));
    }
    let body = &bytes[..declared];
    let mut at = HEADER_LEN;
    let mut json = None;
    let mut bin = None;
    let mut chunk_no = 0usize;
    while at < body.len() {
        let (Some(len), Some(kind)) = (u32_at(body, at), u32_at(body, at + 4)) else {
            return Err(bad(format!(
                "chunk {chunk_no} header at byte {at} is truncated"
            )));
        };
        let start = at + CHUNK_HEADER_LEN;
        let end = start
            .checked_add(len as usize)
            .filter(|&e| e <= body.len())
            .ok_or_else(|| {
                bad(format!(
                    "chunk {chunk_no} declares {len} bytes but only {} remain (truncated?)",
                    body.len().saturating_sub(start)
                ))
            })?;
        let data = &body[start..end];
        match (chunk_no, kind) {
            (0, CHUNK_JSON) => json = Some(data),
            (0, _) => return Err(bad("the first chunk is not a JSON chunk".to_owned())),
            (1, CHUNK_BIN) => bin = Some(data),
            (_, CHUNK_JSON) => return Err(bad(format!("chunk {chunk_no} is a second JSON chunk"))),
            (_, CHUNK_BIN) => {
                return Err(bad(format!("chunk {chunk_no} is a BIN chunk out of place")));
            }
            // Unknown chunk types must be ignored.
            _ => {}
        }
        // Chunks are 4-byte aligned; a final unpadded chunk is tolerated.
        at = end.next_multiple_of(4);
        chunk_no += 1;
    }
    let json = json.ok_or_else(|| bad("no JSON chunk".to_owned()))?;
    Ok(Glb { json, bin })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn glb(json: &[u8], bin: Option<&[u8]>) -> Vec<u8> {
        let pad = |v: &[u8], fill: u8| {
            let mut v = v.to_vec();
            while !v.len().is_multiple_of(4) {
                v.push(fill);
            }
            v
        };
        let json = pad(json, b' ');
        let mut chunks = Vec::new();
        chunks.extend((json.len() as u32).to_le_bytes());
        chunks.extend(b"JSON");
        chunks.extend(&json);
        if let Some(bin) = bin {
            let bin = pad(bin, 0);
            chunks.extend((bin.len() as u32).to_le_bytes());
            chunks.extend(b"BIN\0");
            chunks.extend(&bin);
        }
        let mut out = b"glTF".to_vec();
        out.extend(2u32.to_le_bytes());
        out.extend(((12 + chunks.len()) as u32).to_le_bytes());
        out.extend(chunks);
        out
    }

    #[test]
    fn splits_json_and_bin() {
        let bytes = glb(b"{}", Some(&[1, 2, 3]));
        let g = split("t.glb", &bytes).expect("valid");
        assert_eq!(g.json, b"{}  ");
        assert_eq!(g.bin, Some(&[1u8, 2, 3, 0][..]));
        let no_bin = glb(b"{}", None);
        let g = split("t.glb", &no_bin).expect("valid");
        assert!(g.bin.is_none());
    }

    #[test]
    fn every_truncation_is_an_error_not_a_panic() {
        let bytes = glb(br#"{"asset":{"version":"2.0"}}"#, Some(&[7; 16]));
        for len in 0..bytes.len() {
            let r = split("t.glb", &bytes[..len]);
            assert!(matches!(r, Err(MapError::Glb { .. })), "len {len}: {r:?}");
        }
        // A header whose declared length is smaller than the header itself.
        let mut tiny = bytes.clone();
        tiny[8..12].copy_from_slice(&3u32.to_le_bytes());
        assert!(split("t.glb", &tiny).is_err());
        let mut v3 = bytes;
        v3[4] = 3;
        let e = split("t.glb", &v3).expect_err("version 3");
        assert!(e.to_string().starts_with("t.glb: "), "{e}");
    }
}
