//! Properties every control-stream decode must have, for either direction: the messages (and
//! the error that ends the stream) do not depend on how the bytes are cut into chunks, and the
//! reader never holds more than one frame of unread bytes.

use engine_protocol::messages::{DecodeError, FRAME_PREFIX, FrameReader};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// What a stream decoded to: each message with its canonical postcard bytes (compared instead
/// of the messages, whose floats may be NaN), and the error that ended the stream, if any.
#[derive(Debug)]
pub struct Decoded<T> {
    pub messages: Vec<T>,
    pub canonical: Vec<Vec<u8>>,
    pub error: Option<DecodeError>,
}

/// Decodes `bytes` as a stream pushed `chunk` bytes at a time (the reader drained after each).
pub fn decode_chunked<T: DeserializeOwned + Serialize>(
    bytes: &[u8],
    max: usize,
    chunk: usize,
) -> Decoded<T> {
    let mut reader = FrameReader::new(max);
    let mut out = Decoded {
        messages: Vec::new(),
        canonical: Vec::new(),
        error: None,
    };
    for piece in bytes.chunks(chunk.max(1)) {
        reader.push(piece);
        loop {
            match reader.next_message::<T>() {
                Ok(Some(m)) => {
                    out.canonical
                        .push(postcard::to_allocvec(&m).expect("a decoded message encodes"));
                    out.messages.push(m);
                }
                Ok(None) => break,
                Err(e) => {
                    out.error = Some(e);
                    return out;
                }
            }
        }
        assert!(
            reader.pending().len() < FRAME_PREFIX + max,
            "the reader holds {} unread bytes, more than one frame of {max}",
            reader.pending().len()
        );
    }
    out
}

/// Decodes `bytes` whole and byte by byte and asserts both give the same messages and error.
pub fn decode_checked<T: DeserializeOwned + Serialize>(bytes: &[u8], max: usize) -> Decoded<T> {
    let whole = decode_chunked::<T>(bytes, max, bytes.len());
    // Byte by byte is quadratic in nothing but slow in absolute terms: cap it.
    if bytes.len() <= 4096 {
        let bytewise = decode_chunked::<T>(bytes, max, 1);
        assert_eq!(
            whole.canonical, bytewise.canonical,
            "messages depend on chunking"
        );
        assert_eq!(
            whole.error, bytewise.error,
            "the stream error depends on chunking"
        );
    }
    whole
}
