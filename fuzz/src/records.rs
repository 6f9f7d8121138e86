//! The input format of the stateful targets: a sequence of records `[tag u8][len u16 LE][len
//! bytes]`, each one event (stream bytes, a datagram, time passing, a tick). A truncated last
//! record carries what is left, so every byte string is a valid input.

/// One record: what to do (`tag`, taken modulo the target's number of kinds) and its bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record<'a> {
    pub tag: u8,
    pub bytes: &'a [u8],
}

/// Iterates the records of a fuzz input.
#[derive(Debug, Clone)]
pub struct Records<'a> {
    rest: &'a [u8],
}

impl<'a> Records<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { rest: data }
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = Record<'a>;

    fn next(&mut self) -> Option<Record<'a>> {
        let (&tag, rest) = self.rest.split_first()?;
        let (len, rest) = match rest {
            [a, b, rest @ ..] => (usize::from(u16::from_le_bytes([*a, *b])), rest),
            _ => (0, &[][..]),
        };
        let (bytes, rest) = rest.split_at(len.min(rest.len()));
        self.rest = rest;
        Some(Record { tag, bytes })
    }
}

/// Appends one record (for building seeds). Panics if `bytes` exceed a record's `u16` length.
pub fn push(out: &mut Vec<u8>, tag: u8, bytes: &[u8]) {
    let len = u16::try_from(bytes.len()).expect("a record holds at most 65535 bytes");
    out.push(tag);
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(bytes);
}

/// Milliseconds of simulated time a time record advances: its first two bytes, little-endian.
pub fn millis(bytes: &[u8]) -> u64 {
    match bytes {
        [] => 1,
        [a] => u64::from(*a),
        [a, b, ..] => u64::from(u16::from_le_bytes([*a, *b])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_truncate() {
        let mut data = Vec::new();
        push(&mut data, 1, b"abc");
        push(&mut data, 7, b"");
        data.extend_from_slice(&[3, 10, 0, b'x']);
        let got: Vec<_> = Records::new(&data).collect();
        assert_eq!(
            got,
            vec![
                Record {
                    tag: 1,
                    bytes: b"abc"
                },
                Record { tag: 7, bytes: b"" },
                Record {
                    tag: 3,
                    bytes: b"x"
                },
            ]
        );
        assert_eq!(
            Records::new(&[9]).collect::<Vec<_>>(),
            vec![Record { tag: 9, bytes: b"" }]
        );
    }
}
