//! The envelope of serialized FMU states (little endian, length-prefixed): the layer's own
//! part (magic, versions, identifier, GUID, clock, variable values, checksum) is written
//! field by field here; the model's part inside it is its serde derive ([`crate::state`]).
//! Every read is bounds-checked: random bytes are an error, never a panic or an
//! allocation of a length that the input does not contain.

/// Why bytes could not be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodecError {
    #[error("serialized state is truncated")]
    Truncated,
    #[error("serialized state is invalid: {0}")]
    Invalid(String),
}

/// Appends values to a byte buffer.
#[derive(Default, Debug)]
pub struct StateWriter {
    bytes: Vec<u8>,
}

impl StateWriter {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }
    pub fn put_u8(&mut self, v: u8) {
        self.bytes.push(v);
    }
    pub fn put_bool(&mut self, v: bool) {
        self.bytes.push(u8::from(v));
    }
    pub fn put_u32(&mut self, v: u32) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    pub fn put_u64(&mut self, v: u64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    pub fn put_i64(&mut self, v: i64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    /// Stores the exact bits, so a restored state continues bit for bit.
    pub fn put_f64(&mut self, v: f64) {
        self.put_u64(v.to_bits());
    }
    pub fn put_bytes(&mut self, v: &[u8]) {
        self.put_u64(v.len() as u64);
        self.bytes.extend_from_slice(v);
    }
    pub fn put_str(&mut self, v: &str) {
        self.put_bytes(v.as_bytes());
    }
    pub fn put_f64_slice(&mut self, v: &[f64]) {
        self.put_u64(v.len() as u64);
        for x in v {
            self.put_f64(*x);
        }
    }
}

/// Reads values back, in the order they were written.
#[derive(Debug)]
pub struct StateReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> StateReader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        StateReader { bytes, pos: 0 }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        let end = self.pos.checked_add(n).ok_or(CodecError::Truncated)?;
        let slice = self.bytes.get(self.pos..end).ok_or(CodecError::Truncated)?;
        self.pos = end;
        Ok(slice)
    }
    fn array<const N: usize>(&mut self) -> Result<[u8; N], CodecError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }
    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }
    pub fn get_u8(&mut self) -> Result<u8, CodecError> {
        Ok(self.take(1)?[0])
    }
    pub fn get_bool(&mut self) -> Result<bool, CodecError> {
        match self.get_u8()? {
            0 => Ok(false),
            1 => Ok(true),
            other => Err(CodecError::Invalid(format!("boolean byte {other}"))),
        }
    }
    pub fn get_u32(&mut self) -> Result<u32, CodecError> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    pub fn get_u64(&mut self) -> Result<u64, CodecError> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    pub fn get_i64(&mut self) -> Result<i64, CodecError> {
        Ok(i64::from_le_bytes(self.array()?))
    }
    pub fn get_f64(&mut self) -> Result<f64, CodecError> {
        Ok(f64::from_bits(self.get_u64()?))
    }
    /// A length prefix, checked against the bytes that are left (`unit` bytes per item).
    pub fn get_len(&mut self, unit: usize) -> Result<usize, CodecError> {
        let len = usize::try_from(self.get_u64()?).map_err(|_| CodecError::Truncated)?;
        if len
            .checked_mul(unit.max(1))
            .is_none_or(|n| n > self.remaining())
        {
            return Err(CodecError::Truncated);
        }
        Ok(len)
    }
    pub fn get_bytes(&mut self) -> Result<Vec<u8>, CodecError> {
        let len = self.get_len(1)?;
        Ok(self.take(len)?.to_vec())
    }
    pub fn get_str(&mut self) -> Result<String, CodecError> {
        String::from_utf8(self.get_bytes()?).map_err(|_| CodecError::Invalid("not UTF-8".into()))
    }
    pub fn get_f64_vec(&mut self) -> Result<Vec<f64>, CodecError> {
        let len = self.get_len(8)?;
        (0..len).map(|_| self.get_f64()).collect()
    }
    /// Fails unless every byte was read.
    pub fn finish(&self) -> Result<(), CodecError> {
        if self.remaining() == 0 {
            Ok(())
        } else {
            Err(CodecError::Invalid(format!(
                "{} trailing bytes",
                self.remaining()
            )))
        }
    }
}

/// FNV-1a over bytes: the checksum of serialized states and the seed of the GUID.
/// Not cryptographic; it detects corruption and tells declarations apart.
pub fn fnv1a64(seed: u64, bytes: &[u8]) -> u64 {
    let mut hash = seed;
    for b in bytes {
        hash ^= u64::from(*b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

/// The FNV-1a 64 offset basis.
pub const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_every_bit() {
        let mut w = StateWriter::new();
        w.put_f64(-0.0);
        w.put_f64(f64::MIN_POSITIVE / 3.0);
        w.put_str("kite");
        w.put_f64_slice(&[1.0, 2.5]);
        w.put_bool(true);
        let bytes = w.into_bytes();
        let mut r = StateReader::new(&bytes);
        assert_eq!(r.get_f64().unwrap().to_bits(), (-0.0f64).to_bits());
        assert_eq!(r.get_f64().unwrap(), f64::MIN_POSITIVE / 3.0);
        assert_eq!(r.get_str().unwrap(), "kite");
        assert_eq!(r.get_f64_vec().unwrap(), vec![1.0, 2.5]);
        assert!(r.get_bool().unwrap());
        r.finish().unwrap();
    }

    #[test]
    fn a_huge_length_prefix_is_an_error_not_an_allocation() {
        let mut w = StateWriter::new();
        w.put_u64(u64::MAX);
        let bytes = w.into_bytes();
        assert_eq!(
            StateReader::new(&bytes).get_bytes(),
            Err(CodecError::Truncated)
        );
        assert_eq!(
            StateReader::new(&bytes).get_f64_vec(),
            Err(CodecError::Truncated)
        );
    }

    #[test]
    fn fnv1a_matches_the_published_test_vector() {
        // FNV-1a 64 of "a" is 0xaf63dc4c8601ec8c (Fowler, Noll, Vo test suite).
        assert_eq!(fnv1a64(FNV_OFFSET, b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
