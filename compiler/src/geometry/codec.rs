//! The byte format of the geometry cache: little-endian integers, floats as their IEEE
//! bits (so that a value read back is the value written, bit for bit), and every
//! sequence prefixed by its length. The same writer serialises a cache key's inputs
//! before they are hashed. Reading never panics: every read checks that the bytes are
//! there and returns `None` otherwise.

/// Bytes being written.
#[derive(Default)]
pub struct Writer {
    pub bytes: Vec<u8>,
}

impl Writer {
    pub fn u8(&mut self, v: u8) {
        self.bytes.push(v);
    }

    pub fn bool(&mut self, v: bool) {
        self.u8(u8::from(v));
    }

    pub fn u64(&mut self, v: u64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    pub fn usize(&mut self, v: usize) {
        self.u64(v as u64);
    }

    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }

    pub fn f64s(&mut self, v: &[f64]) {
        self.usize(v.len());
        for &x in v {
            self.f64(x);
        }
    }

    pub fn vec3(&mut self, v: [f64; 3]) {
        for x in v {
            self.f64(x);
        }
    }

    pub fn opt_vec3(&mut self, v: Option<[f64; 3]>) {
        self.bool(v.is_some());
        if let Some(v) = v {
            self.vec3(v);
        }
    }

    /// A length-prefixed byte string (a name, a digest).
    pub fn bytes(&mut self, v: &[u8]) {
        self.usize(v.len());
        self.bytes.extend_from_slice(v);
    }

    pub fn str(&mut self, v: &str) {
        self.bytes(v.as_bytes());
    }
}

/// Bytes being read, from the front.
pub struct Reader<'a> {
    rest: &'a [u8],
}

impl<'a> Reader<'a> {
    pub fn new(bytes: &'a [u8]) -> Reader<'a> {
        Reader { rest: bytes }
    }

    /// Whether every byte was read.
    pub fn done(&self) -> bool {
        self.rest.is_empty()
    }

    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if self.rest.len() < n {
            return None;
        }
        let (head, tail) = self.rest.split_at(n);
        self.rest = tail;
        Some(head)
    }

    pub fn u8(&mut self) -> Option<u8> {
        self.take(1).map(|b| b[0])
    }

    pub fn bool(&mut self) -> Option<bool> {
        match self.u8()? {
            0 => Some(false),
            1 => Some(true),
            _ => None,
        }
    }

    pub fn u64(&mut self) -> Option<u64> {
        let b = self.take(8)?;
        Some(u64::from_le_bytes(b.try_into().ok()?))
    }

    /// A length or index; `None` when it cannot be one of `limit` or fewer items (a
    /// corrupt length must not make the reader allocate without bound).
    pub fn len(&mut self, limit: usize) -> Option<usize> {
        let v = usize::try_from(self.u64()?).ok()?;
        (v <= limit).then_some(v)
    }

    pub fn f64(&mut self) -> Option<f64> {
        self.u64().map(f64::from_bits)
    }

    /// `len` floats, as [`Writer::f64s`] wrote them (after their length).
    pub fn f64s(&mut self) -> Option<Vec<f64>> {
        let n = self.len(self.rest.len() / 8)?;
        (0..n).map(|_| self.f64()).collect()
    }

    pub fn bytes(&mut self) -> Option<&'a [u8]> {
        let n = self.len(self.rest.len())?;
        self.take(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_read_back_bit_for_bit_and_short_input_is_none() {
        let mut w = Writer::default();
        w.u8(7);
        w.bool(true);
        w.f64s(&[0.1, -0.0, f64::MAX, 1e-300]);
        w.str("tool0");
        let bytes = w.bytes;
        let mut r = Reader::new(&bytes);
        assert_eq!(r.u8(), Some(7));
        assert_eq!(r.bool(), Some(true));
        let f = r.f64s().unwrap();
        assert_eq!(f[0].to_bits(), 0.1f64.to_bits());
        assert_eq!(f[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(r.bytes(), Some(&b"tool0"[..]));
        assert!(r.done());
        // Every truncation is refused, never a panic.
        for cut in 0..bytes.len() {
            let mut r = Reader::new(&bytes[..cut]);
            let whole = (|| {
                r.u8()?;
                r.bool()?;
                r.f64s()?;
                r.bytes()
            })();
            assert!(whole.is_none(), "cut at {cut}");
        }
        // A huge length is refused rather than allocated.
        let mut w = Writer::default();
        w.u64(u64::MAX);
        assert!(Reader::new(&w.bytes).f64s().is_none());
    }
}
