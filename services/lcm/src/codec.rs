//! The LCM wire encoding: big-endian primitives, length-prefixed NUL-terminated strings, arrays
//! as consecutive elements, and an 8-byte fingerprint in front of every encoded message.
//!
//! Generated types implement [`Message`]; this module holds the primitive readers and writers
//! they call and the errors they return.

/// An LCM message type (implemented by generated code).
pub trait Message: Sized {
    /// `package.type`, as lcm-gen spells it.
    const TYPE_NAME: &'static str;
    /// The fingerprint written in front of an encoded message (recursive, rotated).
    const FINGERPRINT: u64;
    /// The `.lcm` source text that declares the type.
    const SOURCE: &'static str;
    /// The MCAP `lcm` schema data: [`Self::SOURCE`] followed by the `.lcm` file of every type
    /// the file's structs use (transitively), each once, separated by
    /// `// ---- lcm source of a member type ----` lines.
    const LCM_SCHEMA: &'static str;
    /// JSON Schema (draft 2020-12, compact text) of the type's serde JSON form; none for enums.
    const JSON_SCHEMA: Option<&'static str>;
    /// The encoding starts with an `int64_t utime` (own, or of a leading nested struct): wire
    /// bytes 8..16 hold it, big-endian.
    const UTIME_FIRST: bool;

    /// Encode the members (no fingerprint), as nested members are encoded.
    fn encode_body(&self, w: &mut Writer) -> Result<(), EncodeError>;
    /// Decode the members (no fingerprint).
    fn decode_body(r: &mut Reader<'_>) -> Result<Self, DecodeError>;

    /// Encode with the fingerprint in front: the bytes that go on the wire.
    fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        let mut w = Writer::with_capacity(64);
        w.u64(Self::FINGERPRINT);
        self.encode_body(&mut w)?;
        Ok(w.into_inner())
    }

    /// Decode a whole message: checks the fingerprint and rejects short input and trailing bytes.
    fn decode(buf: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader::new(buf);
        let found = r.u64()?;
        if found != Self::FINGERPRINT {
            return Err(DecodeError::WrongFingerprint {
                type_name: Self::TYPE_NAME,
                expected: Self::FINGERPRINT,
                found,
            });
        }
        let msg = Self::decode_body(&mut r)?;
        if r.remaining() != 0 {
            return Err(DecodeError::TrailingBytes {
                type_name: Self::TYPE_NAME,
                count: r.remaining(),
            });
        }
        Ok(msg)
    }
}

/// Why a message could not be encoded. Nothing is silently truncated.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error("{type_name}.{field} has {actual} element{} but {}", if *actual == 1 { "" } else { "s" }, dimension_text(dimension, *declared))]
    DimensionMismatch {
        type_name: &'static str,
        field: &'static str,
        /// The size member's name, or the fixed size.
        dimension: &'static str,
        declared: i64,
        actual: usize,
    },
    #[error("{type_name}.{field}: string contains a NUL byte at {at}")]
    NulInString {
        type_name: &'static str,
        field: &'static str,
        at: usize,
    },
    #[error("{type_name}.{field}: string of {len} bytes is too long for LCM")]
    StringTooLong {
        type_name: &'static str,
        field: &'static str,
        len: usize,
    },
}

/// Why bytes could not be decoded as a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("truncated: needed {needed} bytes at offset {offset}, {available} available")]
    Truncated {
        offset: usize,
        needed: usize,
        available: usize,
    },
    #[error("wrong fingerprint for {type_name}: expected {expected:#018x}, found {found:#018x}")]
    WrongFingerprint {
        type_name: &'static str,
        expected: u64,
        found: u64,
    },
    #[error("{count} trailing bytes after a complete {type_name}")]
    TrailingBytes {
        type_name: &'static str,
        count: usize,
    },
    #[error("{type_name}.{field}: negative array size {value}")]
    NegativeLength {
        type_name: &'static str,
        field: &'static str,
        value: i64,
    },
    #[error("string at offset {offset}: {reason}")]
    BadString { offset: usize, reason: &'static str },
    #[error("unknown value {value} for enum {type_name}")]
    BadEnum { type_name: &'static str, value: i32 },
}

/// Appends big-endian primitives to a buffer.
#[derive(Debug, Default)]
pub struct Writer {
    buf: Vec<u8>,
}

macro_rules! put {
    ($($name:ident: $t:ty),*) => {$(
        #[inline]
        pub fn $name(&mut self, v: $t) {
            self.buf.extend_from_slice(&v.to_be_bytes());
        }
    )*};
}

macro_rules! put_slice {
    ($($name:ident: $t:ty),*) => {$(
        #[inline]
        pub fn $name(&mut self, v: &[$t]) {
            self.buf.reserve(v.len() * std::mem::size_of::<$t>());
            for x in v {
                self.buf.extend_from_slice(&x.to_be_bytes());
            }
        }
    )*};
}

impl Writer {
    pub fn new() -> Writer {
        Writer::default()
    }

    pub fn with_capacity(n: usize) -> Writer {
        Writer {
            buf: Vec::with_capacity(n),
        }
    }

    pub fn into_inner(self) -> Vec<u8> {
        self.buf
    }

    pub fn len(&self) -> usize {
        self.buf.len()
    }

    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    put!(i8: i8, i16: i16, i32: i32, i64: i64, u64: u64, f32: f32, f64: f64);
    put_slice!(i8_slice: i8, i16_slice: i16, i32_slice: i32, i64_slice: i64, f32_slice: f32, f64_slice: f64);

    #[inline]
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    #[inline]
    pub fn bytes(&mut self, v: &[u8]) {
        self.buf.extend_from_slice(v);
    }

    #[inline]
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }

    pub fn bool_slice(&mut self, v: &[bool]) {
        self.buf.extend(v.iter().map(|&b| b as u8));
    }

    /// int32 length including the terminating NUL, the bytes, NUL.
    pub fn string(
        &mut self,
        type_name: &'static str,
        field: &'static str,
        s: &str,
    ) -> Result<(), EncodeError> {
        if let Some(at) = s.bytes().position(|b| b == 0) {
            return Err(EncodeError::NulInString {
                type_name,
                field,
                at,
            });
        }
        let len = i32::try_from(s.len() + 1).map_err(|_| EncodeError::StringTooLong {
            type_name,
            field,
            len: s.len(),
        })?;
        self.i32(len);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        Ok(())
    }
}

/// Reads big-endian primitives from a byte slice, failing (never panicking) on short input.
#[derive(Debug)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

macro_rules! get {
    ($($name:ident: $t:ty),*) => {$(
        #[inline]
        pub fn $name(&mut self) -> Result<$t, DecodeError> {
            const N: usize = std::mem::size_of::<$t>();
            let b = self.take(N)?;
            let mut a = [0u8; N];
            a.copy_from_slice(b);
            Ok(<$t>::from_be_bytes(a))
        }
    )*};
}

macro_rules! get_vec {
    ($($name:ident: $t:ty),*) => {$(
        pub fn $name(&mut self, n: usize) -> Result<Vec<$t>, DecodeError> {
            const N: usize = std::mem::size_of::<$t>();
            let total = n.checked_mul(N).ok_or(DecodeError::Truncated {
                offset: self.pos,
                needed: usize::MAX,
                available: self.remaining(),
            })?;
            let b = self.take(total)?;
            Ok(b.chunks_exact(N)
                .map(|c| {
                    let mut a = [0u8; N];
                    a.copy_from_slice(c);
                    <$t>::from_be_bytes(a)
                })
                .collect())
        }
    )*};
}

impl<'a> Reader<'a> {
    pub fn new(buf: &'a [u8]) -> Reader<'a> {
        Reader { buf, pos: 0 }
    }

    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub fn position(&self) -> usize {
        self.pos
    }

    #[inline]
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.remaining() < n {
            return Err(DecodeError::Truncated {
                offset: self.pos,
                needed: n,
                available: self.remaining(),
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    get!(i8: i8, i16: i16, i32: i32, i64: i64, u64: u64, f32: f32, f64: f64);
    get_vec!(i8_vec: i8, i16_vec: i16, i32_vec: i32, i64_vec: i64, f32_vec: f32, f64_vec: f64);

    #[inline]
    pub fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take(1)?[0])
    }

    pub fn bytes_vec(&mut self, n: usize) -> Result<Vec<u8>, DecodeError> {
        Ok(self.take(n)?.to_vec())
    }

    /// LCM booleans are int8; any non-zero value is true (as the C and Python decoders do).
    #[inline]
    pub fn bool(&mut self) -> Result<bool, DecodeError> {
        Ok(self.take(1)?[0] != 0)
    }

    pub fn bool_vec(&mut self, n: usize) -> Result<Vec<bool>, DecodeError> {
        Ok(self.take(n)?.iter().map(|&b| b != 0).collect())
    }

    pub fn string(&mut self) -> Result<String, DecodeError> {
        let offset = self.pos;
        let len = self.i32()?;
        if len <= 0 {
            return Err(DecodeError::BadString {
                offset,
                reason: "length must count the NUL",
            });
        }
        let b = self.take(len as usize)?;
        let (body, nul) = b.split_at(b.len() - 1);
        if nul != [0] {
            return Err(DecodeError::BadString {
                offset,
                reason: "missing NUL terminator",
            });
        }
        String::from_utf8(body.to_vec()).map_err(|_| DecodeError::BadString {
            offset,
            reason: "not valid UTF-8",
        })
    }

    /// A capacity for `n` elements of at least `min_size` bytes each that the remaining input
    /// can actually hold, so that a lying size field cannot make decode allocate gigabytes.
    pub fn capacity_for(&self, n: usize, min_size: usize) -> usize {
        n.min(self.remaining() / min_size.max(1))
    }
}

/// Check an array's length against its declared dimension before encoding.
#[inline]
/// The second half of a dimension mismatch: a fixed length or a length member's value.
fn dimension_text(dimension: &str, declared: i64) -> String {
    if dimension.parse::<i64>().is_ok() {
        format!("its declared length is {declared}")
    } else {
        format!("its length member {dimension} says {declared}")
    }
}

pub fn check_len(
    type_name: &'static str,
    field: &'static str,
    dimension: &'static str,
    declared: i64,
    actual: usize,
) -> Result<(), EncodeError> {
    if declared < 0 || declared as u64 != actual as u64 {
        return Err(EncodeError::DimensionMismatch {
            type_name,
            field,
            dimension,
            declared,
            actual,
        });
    }
    Ok(())
}

/// Turn a decoded size member into an element count, rejecting negative sizes.
#[inline]
pub fn dim(type_name: &'static str, field: &'static str, value: i64) -> Result<usize, DecodeError> {
    usize::try_from(value).map_err(|_| DecodeError::NegativeLength {
        type_name,
        field,
        value,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_big_endian() {
        let mut w = Writer::new();
        w.i16(0x0102);
        w.i32(-2);
        w.f64(1.0);
        w.string("t", "f", "ab").unwrap();
        w.bool(true);
        assert_eq!(
            w.into_inner(),
            [
                1, 2, 0xff, 0xff, 0xff, 0xfe, 0x3f, 0xf0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 3, b'a', b'b',
                0, 1
            ]
        );
    }

    #[test]
    fn reader_rejects_short_and_bad_strings() {
        let mut r = Reader::new(&[0, 0, 0]);
        assert_eq!(
            r.i32(),
            Err(DecodeError::Truncated {
                offset: 0,
                needed: 4,
                available: 3
            })
        );
        let mut r = Reader::new(&[0, 0, 0, 2, b'a', b'b']);
        assert!(matches!(
            r.string(),
            Err(DecodeError::BadString {
                reason: "missing NUL terminator",
                ..
            })
        ));
        let mut r = Reader::new(&[0, 0, 0, 0]);
        assert!(matches!(r.string(), Err(DecodeError::BadString { .. })));
        let mut r = Reader::new(&[0x7f, 0xff, 0xff, 0xff]);
        assert!(matches!(
            r.string(),
            Err(DecodeError::Truncated {
                needed: 0x7fffffff,
                ..
            })
        ));
        let r = Reader::new(&[0; 16]);
        assert_eq!(r.capacity_for(1 << 30, 8), 2);
    }

    #[test]
    fn string_with_nul_is_an_encode_error() {
        let mut w = Writer::new();
        assert_eq!(
            w.string("p.t", "name", "a\0b"),
            Err(EncodeError::NulInString {
                type_name: "p.t",
                field: "name",
                at: 1
            })
        );
    }

    #[test]
    fn dimension_checks() {
        assert!(check_len("p.t", "data", "size", 3, 3).is_ok());
        assert_eq!(
            check_len("p.t", "data", "size", 2, 3),
            Err(EncodeError::DimensionMismatch {
                type_name: "p.t",
                field: "data",
                dimension: "size",
                declared: 2,
                actual: 3
            })
        );
        assert!(check_len("p.t", "data", "size", -1, 0).is_err());
        assert_eq!(
            dim("p.t", "data", -5),
            Err(DecodeError::NegativeLength {
                type_name: "p.t",
                field: "data",
                value: -5
            })
        );
    }
}
