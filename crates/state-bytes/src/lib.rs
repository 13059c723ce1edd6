//! A small little-endian byte format for serialized FMU states: explicit fields, never
//! raw memory. Every `f64` is written as its IEEE-754 bit pattern, so values round-trip
//! exactly. Each type that goes into a state implements [`StateBytes`] next to its
//! definition; an FMU adapter composes them.

/// A type that writes itself into an FMU state and reads itself back. `read` checks
/// what the bytes alone can tell (lengths, tags); consistency with the model that the
/// state is restored into is checked by the type's own `validate` when it is restored.
pub trait StateBytes: Sized {
    /// Appends the value's fields.
    fn write(&self, w: &mut ByteWriter);
    /// Reads a value written by [`StateBytes::write`]; errors name the field.
    fn read(r: &mut ByteReader) -> ReadResult<Self>;
}

impl<T: StateBytes> StateBytes for Option<T> {
    fn write(&self, w: &mut ByteWriter) {
        w.bool(self.is_some());
        if let Some(v) = self {
            v.write(w);
        }
    }
    fn read(r: &mut ByteReader) -> ReadResult<Self> {
        Ok(if r.bool("presence flag")? {
            Some(T::read(r)?)
        } else {
            None
        })
    }
}

/// Appends fields to a byte vector.
#[derive(Debug, Default)]
pub struct ByteWriter {
    buf: Vec<u8>,
}

impl ByteWriter {
    /// An empty writer.
    pub fn new() -> Self {
        ByteWriter::default()
    }

    /// The bytes written.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// Raw bytes (magic numbers).
    pub fn raw(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }

    /// One byte.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A boolean as one byte 0/1.
    pub fn bool(&mut self, v: bool) {
        self.u8(v as u8);
    }

    /// u32, little endian.
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// i32, little endian.
    pub fn i32(&mut self, v: i32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// u64, little endian.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// f64 as its bit pattern, little endian.
    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }

    /// A length (u32) and the values.
    pub fn f64s(&mut self, v: &[f64]) {
        self.len(v.len());
        for x in v {
            self.f64(*x);
        }
    }

    /// A length as u32.
    pub fn len(&mut self, n: usize) {
        self.u32(u32::try_from(n).expect("length fits in u32"));
    }

    /// A UTF-8 string: length (u32) and bytes.
    pub fn str(&mut self, s: &str) {
        self.len(s.len());
        self.raw(s.as_bytes());
    }
}

/// Reads fields written by [`ByteWriter`]; every error names what was being read.
#[derive(Debug)]
pub struct ByteReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

/// Result of reading.
pub type ReadResult<T> = std::result::Result<T, String>;

impl<'a> ByteReader<'a> {
    /// A reader over `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        ByteReader { buf, pos: 0 }
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// `n` raw bytes.
    pub fn raw(&mut self, n: usize, what: &str) -> ReadResult<&'a [u8]> {
        if self.remaining() < n {
            return Err(format!(
                "truncated FMU state: {what} needs {n} bytes at offset {}, {} left",
                self.pos,
                self.remaining()
            ));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> ReadResult<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.raw(N, what)?);
        Ok(a)
    }

    /// One byte.
    pub fn u8(&mut self, what: &str) -> ReadResult<u8> {
        Ok(self.raw(1, what)?[0])
    }

    /// A boolean byte (0 or 1).
    pub fn bool(&mut self, what: &str) -> ReadResult<bool> {
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(format!("corrupt FMU state: {what} = {b} is not a boolean")),
        }
    }

    /// u32.
    pub fn u32(&mut self, what: &str) -> ReadResult<u32> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    /// i32.
    pub fn i32(&mut self, what: &str) -> ReadResult<i32> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    /// u64.
    pub fn u64(&mut self, what: &str) -> ReadResult<u64> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }

    /// f64 from its bit pattern.
    pub fn f64(&mut self, what: &str) -> ReadResult<f64> {
        Ok(f64::from_bits(self.u64(what)?))
    }

    /// A length, checked against the bytes left (each element at least `min_size` bytes).
    pub fn len(&mut self, what: &str, min_size: usize) -> ReadResult<usize> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(min_size) > self.remaining() {
            return Err(format!(
                "corrupt FMU state: {what} claims {n} entries, only {} bytes left",
                self.remaining()
            ));
        }
        Ok(n)
    }

    /// A length-prefixed f64 vector.
    pub fn f64s(&mut self, what: &str) -> ReadResult<Vec<f64>> {
        let n = self.len(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// A fixed number of f64 values.
    pub fn f64_array<const N: usize>(&mut self, what: &str) -> ReadResult<[f64; N]> {
        let mut a = [0.0; N];
        for v in &mut a {
            *v = self.f64(what)?;
        }
        Ok(a)
    }

    /// A length-prefixed UTF-8 string.
    pub fn str(&mut self, what: &str) -> ReadResult<String> {
        let n = self.len(what, 1)?;
        let b = self.raw(n, what)?;
        String::from_utf8(b.to_vec()).map_err(|_| format!("corrupt FMU state: {what} is not UTF-8"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_truncation() {
        let mut w = ByteWriter::new();
        w.raw(b"MAGC");
        w.u32(7);
        w.f64(-0.1);
        w.f64s(&[1.5, f64::MIN_POSITIVE]);
        w.str("fixed-mass:1");
        w.bool(true);
        w.i32(-3);
        let bytes = w.into_bytes();
        let mut r = ByteReader::new(&bytes);
        assert_eq!(r.raw(4, "magic").unwrap(), b"MAGC");
        assert_eq!(r.u32("v").unwrap(), 7);
        assert_eq!(r.f64("x").unwrap().to_bits(), (-0.1f64).to_bits());
        assert_eq!(r.f64s("y").unwrap(), vec![1.5, f64::MIN_POSITIVE]);
        assert_eq!(r.str("s").unwrap(), "fixed-mass:1");
        assert!(r.bool("b").unwrap());
        assert_eq!(r.i32("i").unwrap(), -3);
        assert_eq!(r.remaining(), 0);
        let mut r = ByteReader::new(&bytes[..10]);
        r.raw(4, "magic").unwrap();
        r.u32("v").unwrap();
        assert!(r.f64("x").unwrap_err().contains("truncated"));
        let mut r = ByteReader::new(&[255, 255, 255, 255]);
        assert!(r.f64s("y").unwrap_err().contains("corrupt"));
    }
}
