//! Bit-level reader and writer for the snapshot codec: least-significant-bit-first packing into
//! bytes, plus the two variable-length codes the codec uses (Elias–gamma style exp-Golomb for
//! unsigned values and a sign–magnitude variant for signed ones). The reader never panics: every
//! read past the end or any over-long code is a [`BitError`].

/// A bit read went past the end of the buffer, or a variable-length code was longer than any
/// value the codec writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BitError {
    Truncated,
    CodeTooLong,
}

/// Appends bits to a byte vector it owns. [`BitWriter::finish`] flushes the last partial byte
/// and hands the vector back.
#[derive(Debug)]
pub struct BitWriter {
    buf: Vec<u8>,
    acc: u64,
    pending: u32,
}

/// A position to roll a [`BitWriter`] back to.
#[derive(Debug, Clone, Copy)]
pub struct Mark {
    len: usize,
    acc: u64,
    pending: u32,
}

impl Mark {
    pub fn bits(&self) -> usize {
        self.len * 8 + self.pending as usize
    }
}

impl BitWriter {
    /// Appends after whatever `buf` already holds (whole bytes).
    pub fn new(buf: Vec<u8>) -> Self {
        Self {
            buf,
            acc: 0,
            pending: 0,
        }
    }

    /// Writes the low `bits` bits of `value` (`bits` ≤ 33). Bits collect in a 64-bit
    /// accumulator that is flushed 32 bits at a time.
    #[inline(always)]
    pub fn write(&mut self, value: u64, bits: u32) {
        debug_assert!(bits <= 33);
        self.acc |= (value & ((1u64 << bits) - 1)) << self.pending;
        self.pending += bits;
        while self.pending >= 32 {
            self.buf.extend_from_slice(&(self.acc as u32).to_le_bytes());
            self.acc >>= 32;
            self.pending -= 32;
        }
    }

    #[inline(always)]
    pub fn write_bool(&mut self, bit: bool) {
        self.write(u64::from(bit), 1);
    }

    /// Exp-Golomb code of `value`: `z` zero bits, a one, then the low `z` bits of `value + 1`,
    /// where `z = floor(log2(value + 1))`. Zero costs one bit.
    #[inline(always)]
    pub fn write_unsigned(&mut self, value: u32) {
        let x = u64::from(value) + 1;
        let z = 63 - x.leading_zeros();
        let low = x & ((1u64 << z) - 1);
        if z < 16 {
            self.write(((low << 1) | 1) << z, 2 * z + 1);
        } else {
            self.write(1u64 << z, z + 1);
            self.write(low, z);
        }
    }

    /// Sign–magnitude exp-Golomb: magnitude as [`write_unsigned`](Self::write_unsigned), then a
    /// sign bit when it is not zero.
    #[inline(always)]
    pub fn write_signed(&mut self, value: i32) {
        let magnitude = value.unsigned_abs();
        self.write_unsigned(magnitude);
        if magnitude != 0 {
            self.write_bool(value < 0);
        }
    }

    /// Bits held, including whatever the buffer held before and the pending partial byte.
    #[inline]
    pub fn bit_len(&self) -> usize {
        self.buf.len() * 8 + self.pending as usize
    }

    #[inline]
    pub fn checkpoint(&self) -> Mark {
        Mark {
            len: self.buf.len(),
            acc: self.acc,
            pending: self.pending,
        }
    }

    /// Forgets everything written after `mark`.
    #[inline]
    pub fn rollback(&mut self, mark: Mark) {
        self.buf.truncate(mark.len);
        self.acc = mark.acc;
        self.pending = mark.pending;
    }

    pub fn finish(mut self) -> Vec<u8> {
        let bytes = self.pending.div_ceil(8) as usize;
        self.buf.extend_from_slice(&self.acc.to_le_bytes()[..bytes]);
        self.buf
    }
}

/// Bits an exp-Golomb code of `value` takes.
#[inline]
pub fn unsigned_bits(value: u32) -> u32 {
    let z = 63 - (u64::from(value) + 1).leading_zeros();
    2 * z + 1
}

/// Bits a sign–magnitude code of `value` takes.
#[inline]
pub fn signed_bits(value: i32) -> u32 {
    let magnitude = value.unsigned_abs();
    unsigned_bits(magnitude) + u32::from(magnitude != 0)
}

/// Reads bits written by [`BitWriter`].
#[derive(Debug)]
pub struct BitReader<'a> {
    data: &'a [u8],
    /// Next bit to read, counted from the start of `data`.
    pos: usize,
}

impl<'a> BitReader<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }

    pub fn remaining_bits(&self) -> usize {
        self.data.len() * 8 - self.pos
    }

    /// Up to 57 bits from the current position without consuming them; missing bits past the
    /// end read as zero (callers check [`remaining_bits`](Self::remaining_bits)).
    #[inline]
    fn peek64(&self) -> u64 {
        let byte = self.pos / 8;
        let shift = self.pos % 8;
        let mut word = [0u8; 8];
        let end = (byte + 8).min(self.data.len());
        if byte < end {
            word[..end - byte].copy_from_slice(&self.data[byte..end]);
        }
        u64::from_le_bytes(word) >> shift
    }

    /// Reads `bits` bits (≤ 32).
    #[inline]
    pub fn read(&mut self, bits: u32) -> Result<u64, BitError> {
        debug_assert!(bits <= 32);
        if (bits as usize) > self.remaining_bits() {
            return Err(BitError::Truncated);
        }
        let value = self.peek64() & ((1u64 << bits) - 1);
        self.pos += bits as usize;
        Ok(value)
    }

    #[inline]
    pub fn read_bool(&mut self) -> Result<bool, BitError> {
        Ok(self.read(1)? == 1)
    }

    /// Reads an exp-Golomb code; codes for values above `u32::MAX` are rejected.
    #[inline]
    pub fn read_unsigned(&mut self) -> Result<u32, BitError> {
        let word = self.peek64();
        let z = word.trailing_zeros();
        if (z as usize) >= self.remaining_bits() {
            return Err(BitError::Truncated);
        }
        if z > 32 {
            return Err(BitError::CodeTooLong);
        }
        self.pos += z as usize + 1;
        let low = self.read(z)?;
        let x = (1u64 << z) | low;
        u32::try_from(x - 1).map_err(|_| BitError::CodeTooLong)
    }

    #[inline]
    pub fn read_signed(&mut self) -> Result<i32, BitError> {
        let magnitude = self.read_unsigned()?;
        if magnitude == 0 {
            return Ok(0);
        }
        let negative = self.read_bool()?;
        let magnitude = i64::from(magnitude);
        let value = if negative { -magnitude } else { magnitude };
        i32::try_from(value).map_err(|_| BitError::CodeTooLong)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_and_variable_codes_round_trip() {
        let unsigned = [0u32, 1, 2, 3, 6, 7, 100, 65_535, 65_536, 1 << 30, u32::MAX];
        let signed = [0i32, 1, -1, 2, -2, 1000, -1000, i32::MAX, i32::MIN + 1];
        let mut w = BitWriter::new(Vec::new());
        let mut expected_bits = 0;
        for (i, &u) in unsigned.iter().enumerate() {
            w.write(i as u64 & 0x1f, 5);
            w.write_unsigned(u);
            expected_bits += 5 + unsigned_bits(u) as usize;
        }
        for &s in &signed {
            w.write_signed(s);
            expected_bits += signed_bits(s) as usize;
        }
        w.write(0xdead_beef, 32);
        expected_bits += 32;
        assert_eq!(w.bit_len(), expected_bits);
        let mark = w.checkpoint();
        w.write_unsigned(12345);
        w.rollback(mark);
        assert_eq!(w.bit_len(), expected_bits);
        let buf = w.finish();
        assert_eq!(buf.len(), expected_bits.div_ceil(8));

        let mut r = BitReader::new(&buf);
        for (i, &u) in unsigned.iter().enumerate() {
            assert_eq!(r.read(5).unwrap(), i as u64 & 0x1f);
            assert_eq!(r.read_unsigned().unwrap(), u);
        }
        for &s in &signed {
            assert_eq!(r.read_signed().unwrap(), s);
        }
        assert_eq!(r.read(32).unwrap(), 0xdead_beef);
        assert!(r.remaining_bits() < 8);
    }

    #[test]
    fn small_values_are_short() {
        assert_eq!(unsigned_bits(0), 1);
        assert_eq!(unsigned_bits(1), 3);
        assert_eq!(unsigned_bits(2), 3);
        assert_eq!(unsigned_bits(3), 5);
        assert_eq!(signed_bits(0), 1);
        assert_eq!(signed_bits(-1), 4);
    }

    #[test]
    fn reads_past_the_end_are_errors() {
        let mut r = BitReader::new(&[0xff]);
        assert_eq!(r.read(8).unwrap(), 0xff);
        assert_eq!(r.read(1), Err(BitError::Truncated));
        // All zeros: an exp-Golomb code that never ends.
        let mut r = BitReader::new(&[0u8; 16]);
        assert_eq!(r.read_unsigned(), Err(BitError::CodeTooLong));
        let mut r = BitReader::new(&[0u8; 2]);
        assert_eq!(r.read_unsigned(), Err(BitError::Truncated));
        // A code announcing 8 low bits with only 3 left.
        let mut r = BitReader::new(&[0b0000_0000, 0b0000_0001]);
        assert_eq!(r.read_unsigned(), Err(BitError::Truncated));
    }
}
