//! Schema-driven binary decoders: ROS 2 CDR (XCDR1 and plain XCDR2, both byte orders) and the
//! ROS 1 serialization. One walker over a [`Layout`], parameterised by alignment, byte order and
//! string encoding.
//!
//! CDR alignment is relative to the first byte after the 4-byte encapsulation header; every
//! primitive is aligned to its own size, capped at 8 (XCDR1) or 4 (XCDR2). ROS 1 has no
//! alignment and no string terminators. Sequence lengths are checked against the bytes left
//! before anything is allocated, so a corrupt length cannot exhaust memory.

use crate::msgdef::{Arity, FieldLayout, Layout, Primitive, StructLayout};
use crate::value::Value;
use alc_core::Limits;

/// Why a message could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("at byte {offset}: {what}")]
pub struct WireError {
    pub offset: usize,
    pub what: String,
}

/// A decoded message and how many bytes followed it.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    pub value: Value,
    /// Bytes left after the last field.
    pub trailing: usize,
}

/// The CDR representation named by an encapsulation header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CdrKind {
    pub little_endian: bool,
    pub max_align: usize,
}

/// Reads the 4-byte encapsulation header.
pub fn cdr_kind(data: &[u8]) -> Result<CdrKind, WireError> {
    let Some(head) = data.get(..4) else {
        return Err(WireError {
            offset: 0,
            what: format!("{} bytes is too short for a CDR encapsulation header", data.len()),
        });
    };
    match (head[0], head[1]) {
        (0x00, 0x00) => Ok(CdrKind { little_endian: false, max_align: 8 }),
        (0x00, 0x01) => Ok(CdrKind { little_endian: true, max_align: 8 }),
        (0x00, 0x06) => Ok(CdrKind { little_endian: false, max_align: 4 }),
        (0x00, 0x07) => Ok(CdrKind { little_endian: true, max_align: 4 }),
        (a, b) => Err(WireError {
            offset: 0,
            what: format!("unsupported CDR representation {a:#04x} {b:#04x} (plain XCDR1/XCDR2 only)"),
        }),
    }
}

/// Decodes a CDR message (with its encapsulation header) against `layout`.
pub fn decode_cdr(layout: &StructLayout, data: &[u8], limits: &Limits) -> Result<Decoded, WireError> {
    let kind = cdr_kind(data)?;
    let mut w = Wire {
        buf: data,
        pos: 4,
        origin: 4,
        le: kind.little_endian,
        max_align: kind.max_align,
        ros1: false,
        max_array_len: limits.max_array_len,
    };
    let value = w.read_struct(layout)?;
    Ok(Decoded { value, trailing: data.len() - w.pos })
}

/// Decodes a ROS 1 serialized message against `layout`.
pub fn decode_ros1(layout: &StructLayout, data: &[u8], limits: &Limits) -> Result<Decoded, WireError> {
    let mut w =
        Wire { buf: data, pos: 0, origin: 0, le: true, max_align: 0, ros1: true, max_array_len: limits.max_array_len };
    let value = w.read_struct(layout)?;
    Ok(Decoded { value, trailing: data.len() - w.pos })
}

struct Wire<'a> {
    buf: &'a [u8],
    pos: usize,
    origin: usize,
    le: bool,
    max_align: usize,
    ros1: bool,
    max_array_len: u64,
}

macro_rules! read_num {
    ($self:ident, $t:ty) => {{
        const N: usize = std::mem::size_of::<$t>();
        $self.align(N)?;
        let b: [u8; N] = $self.take(N)?.try_into().expect("take returns N bytes");
        if $self.le { <$t>::from_le_bytes(b) } else { <$t>::from_be_bytes(b) }
    }};
}

impl<'a> Wire<'a> {
    fn err(&self, what: impl Into<String>) -> WireError {
        WireError { offset: self.pos, what: what.into() }
    }

    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn align(&mut self, size: usize) -> Result<(), WireError> {
        if self.max_align == 0 {
            return Ok(());
        }
        let a = size.min(self.max_align);
        let rel = self.pos - self.origin;
        let pad = (a - rel % a) % a;
        if pad > self.remaining() {
            return Err(self.err("message ends inside alignment padding"));
        }
        self.pos += pad;
        Ok(())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], WireError> {
        if n > self.remaining() {
            return Err(self.err(format!("need {n} bytes, {} left", self.remaining())));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn read_u32(&mut self) -> Result<u32, WireError> {
        Ok(read_num!(self, u32))
    }

    fn read_struct(&mut self, layout: &StructLayout) -> Result<Value, WireError> {
        let mut fields = Vec::with_capacity(layout.fields.len());
        for f in &layout.fields {
            let v = self.read_field(f).map_err(|e| WireError {
                offset: e.offset,
                what: format!("field `{}` of `{}`: {}", f.name, layout.type_name, e.what),
            })?;
            fields.push((f.name.clone(), v));
        }
        Ok(Value::Struct(fields))
    }

    fn read_field(&mut self, f: &FieldLayout) -> Result<Value, WireError> {
        let n = match f.arity {
            Arity::Single => return self.read_element(&f.element),
            Arity::Fixed(n) => n,
            Arity::Sequence => {
                let n = self.read_u32()? as usize;
                let min = min_size(&f.element, 0).max(1);
                if n.saturating_mul(min) > self.remaining() {
                    return Err(
                        self.err(format!("sequence of {n} elements cannot fit in the {} bytes left", self.remaining()))
                    );
                }
                n
            }
        };
        self.read_array(&f.element, n)
    }

    fn read_array(&mut self, element: &Layout, n: usize) -> Result<Value, WireError> {
        match element {
            Layout::Primitive(Primitive::UInt8) => Ok(Value::Bytes(self.take(n)?.to_vec())),
            Layout::Primitive(Primitive::Float32) => {
                Ok(Value::F32s(self.read_floats(n, f32::from_le_bytes, f32::from_be_bytes)?))
            }
            Layout::Primitive(Primitive::Float64) => {
                Ok(Value::F64s(self.read_floats(n, f64::from_le_bytes, f64::from_be_bytes)?))
            }
            other => {
                let max = self.max_array_len;
                if n as u64 > max {
                    return Err(self.err(format!("array of {n} elements; limits.max_array_len allows {max}")));
                }
                let min = min_size(other, 0).max(1);
                if n.saturating_mul(min) > self.remaining() {
                    return Err(self.err(format!("{n} elements cannot fit in the {} bytes left", self.remaining())));
                }
                let mut items = Vec::with_capacity(n);
                for _ in 0..n {
                    items.push(self.read_element(other)?);
                }
                Ok(Value::Array(items))
            }
        }
    }

    /// `n` floats of `N` bytes in one aligned block.
    fn read_floats<T, const N: usize>(
        &mut self,
        n: usize,
        le: fn([u8; N]) -> T,
        be: fn([u8; N]) -> T,
    ) -> Result<Vec<T>, WireError> {
        self.align(N)?;
        let bytes = self.take(n.checked_mul(N).ok_or_else(|| self.err("array too long"))?)?;
        let from = if self.le { le } else { be };
        Ok(bytes.chunks_exact(N).map(|c| from(c.try_into().expect("chunks of N bytes"))).collect())
    }

    fn read_element(&mut self, element: &Layout) -> Result<Value, WireError> {
        match element {
            Layout::Struct(s) => self.read_struct(s),
            Layout::Primitive(p) => self.read_primitive(*p),
        }
    }

    fn read_primitive(&mut self, p: Primitive) -> Result<Value, WireError> {
        Ok(match p {
            Primitive::Bool => Value::Bool(self.take(1)?[0] != 0),
            Primitive::Int8 => Value::I64(i64::from(self.take(1)?[0] as i8)),
            Primitive::UInt8 => Value::U64(u64::from(self.take(1)?[0])),
            Primitive::Int16 => Value::I64(i64::from(read_num!(self, i16))),
            Primitive::UInt16 => Value::U64(u64::from(read_num!(self, u16))),
            Primitive::Int32 => Value::I64(i64::from(read_num!(self, i32))),
            Primitive::UInt32 => Value::U64(u64::from(read_num!(self, u32))),
            Primitive::Int64 => Value::I64(read_num!(self, i64)),
            Primitive::UInt64 => Value::U64(read_num!(self, u64)),
            Primitive::Float32 => Value::F64(f64::from(read_num!(self, f32))),
            Primitive::Float64 => Value::F64(read_num!(self, f64)),
            Primitive::String => Value::String(self.read_string()?),
            Primitive::WString => Value::String(self.read_wstring()?),
            Primitive::Time => {
                let secs = read_num!(self, u32);
                let nsecs = read_num!(self, u32);
                time_value(i64::from(secs), i64::from(nsecs))
            }
            Primitive::Duration => {
                let secs = read_num!(self, i32);
                let nsecs = read_num!(self, i32);
                time_value(i64::from(secs), i64::from(nsecs))
            }
        })
    }

    fn read_string(&mut self) -> Result<String, WireError> {
        let len = self.read_u32()? as usize;
        let mut bytes = self.take(len)?;
        if !self.ros1 {
            // CDR strings count and carry a terminating NUL; some writers emit length 0 for "".
            if let Some((&0, head)) = bytes.split_last() {
                bytes = head;
            }
        }
        Ok(String::from_utf8_lossy(bytes).into_owned())
    }

    /// Wide strings: a count of characters, then 4-byte (XCDR1) or 2-byte (XCDR2) units.
    fn read_wstring(&mut self) -> Result<String, WireError> {
        let len = self.read_u32()? as usize;
        let unit = if self.max_align == 4 { 2 } else { 4 };
        let bytes = self.take(len.checked_mul(unit).ok_or_else(|| self.err("wstring too long"))?)?;
        let le = self.le;
        let chars = bytes.chunks_exact(unit).map(|c| {
            let code = match (unit, le) {
                (2, true) => u32::from(u16::from_le_bytes([c[0], c[1]])),
                (2, false) => u32::from(u16::from_be_bytes([c[0], c[1]])),
                (_, true) => u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                (_, false) => u32::from_be_bytes([c[0], c[1], c[2], c[3]]),
            };
            char::from_u32(code).unwrap_or(char::REPLACEMENT_CHARACTER)
        });
        Ok(chars.filter(|&c| c != '\0').collect())
    }
}

fn time_value(secs: i64, nsecs: i64) -> Value {
    Value::Struct(vec![("secs".into(), Value::I64(secs)), ("nsecs".into(), Value::I64(nsecs))])
}

/// The fewest bytes an element can occupy on the wire (no alignment counted).
fn min_size(layout: &Layout, depth: usize) -> usize {
    match layout {
        Layout::Primitive(p) => p.size().unwrap_or(4),
        Layout::Struct(s) if depth < 32 => s
            .fields
            .iter()
            .map(|f| match f.arity {
                Arity::Single => min_size(&f.element, depth + 1),
                Arity::Fixed(n) => n.saturating_mul(min_size(&f.element, depth + 1)),
                Arity::Sequence => 4,
            })
            .fold(0usize, usize::saturating_add),
        Layout::Struct(_) => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgdef::{Dialect, Registry};

    fn layout(text: &str, dialect: Dialect) -> std::sync::Arc<StructLayout> {
        Registry::parse("t/T", text, dialect).expect("parse").compile("t/T", None).expect("compile")
    }

    #[test]
    fn cdr_alignment_float64_seq_after_float32() {
        // float32 a; float64[] b  — the sequence length aligns to 4, its elements to 8.
        let l = layout("float32 a\nfloat64[] b\n", Dialect::Ros2);
        let mut d = vec![0, 1, 0, 0];
        d.extend(1.5f32.to_le_bytes()); // rel 0..4
        d.extend(2u32.to_le_bytes()); // rel 4..8
        d.extend(2.0f64.to_le_bytes()); // rel 8..16 (already aligned)
        d.extend((-3.0f64).to_le_bytes());
        let out = decode_cdr(&l, &d, &Limits::DEFAULT).expect("decodes");
        assert_eq!(out.trailing, 0);
        assert_eq!(out.value.get("b"), Some(&Value::F64s(vec![2.0, -3.0])));

        // uint8 a; float64[] b — length at rel 4, elements at rel 8.
        let l = layout("uint8 a\nfloat64[] b\n", Dialect::Ros2);
        let mut d = vec![0, 1, 0, 0, 7, 0, 0, 0];
        d.extend(1u32.to_le_bytes());
        d.extend(4.25f64.to_le_bytes());
        let out = decode_cdr(&l, &d, &Limits::DEFAULT).expect("decodes");
        assert_eq!(out.value.get("b"), Some(&Value::F64s(vec![4.25])));
    }

    #[test]
    fn cdr_big_endian_and_strings() {
        let l = layout("string s\nint16 v\n", Dialect::Ros2);
        let mut d = vec![0, 0, 0, 0];
        d.extend(3u32.to_be_bytes());
        d.extend(b"hi\0");
        d.push(0); // pad to 2
        d.extend((-2i16).to_be_bytes());
        let out = decode_cdr(&l, &d, &Limits::DEFAULT).expect("decodes");
        assert_eq!(out.value.get("s"), Some(&Value::String("hi".into())));
        assert_eq!(out.value.get("v"), Some(&Value::I64(-2)));
    }

    #[test]
    fn corrupt_sequence_length_is_an_error_not_an_allocation() {
        let l = layout("float64[] b\n", Dialect::Ros2);
        let mut d = vec![0, 1, 0, 0];
        d.extend(u32::MAX.to_le_bytes());
        let err = decode_cdr(&l, &d, &Limits::DEFAULT).expect_err("must fail");
        assert!(err.what.contains("cannot fit"), "{err}");
        assert!(cdr_kind(&[0, 3, 0, 0]).is_err());
        assert!(cdr_kind(&[0]).is_err());
    }

    #[test]
    fn ros1_has_no_alignment_and_time_is_two_u32() {
        let l = layout("uint8 a\nfloat64 b\ntime t\nstring s\n", Dialect::Ros1);
        let mut d = vec![9];
        d.extend(0.5f64.to_le_bytes());
        d.extend(10u32.to_le_bytes());
        d.extend(20u32.to_le_bytes());
        d.extend(2u32.to_le_bytes());
        d.extend(b"ok");
        let out = decode_ros1(&l, &d, &Limits::DEFAULT).expect("decodes");
        assert_eq!(out.trailing, 0);
        assert_eq!(out.value.path("t.nsecs"), Some(&Value::I64(20)));
        assert_eq!(out.value.get("s"), Some(&Value::String("ok".into())));
    }
}

#[cfg(test)]
mod fuzz {
    //! Arbitrary bytes against real layouts: the decoders return errors, never panic or
    //! allocate beyond the input.
    use super::*;
    use crate::catalog::ros2_registry;
    use crate::msgdef::{Dialect, Registry};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn cdr_never_panics(data in proptest::collection::vec(any::<u8>(), 0..600), which in 0usize..4) {
            let ty = ["alc_msgs/msg/LanePerception", "sensor_msgs/msg/CameraInfo", "nav_msgs/msg/Odometry", "alc_msgs/msg/LanePlan"][which];
            let layout = ros2_registry().compile(ty, None).expect("catalogue");
            let mut framed = vec![0, 1, 0, 0];
            framed.extend(&data);
            let _ = decode_cdr(&layout, &framed, &Limits::DEFAULT);
            let _ = decode_cdr(&layout, &data, &Limits::DEFAULT);
        }

        #[test]
        fn ros1_never_panics(data in proptest::collection::vec(any::<u8>(), 0..400)) {
            let text = "Header header\nstring name\nfloat64[] xs\nuint8[4] b\ntime t\nInner[] inner\n===\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n===\nMSG: p/Inner\nint16 a\nstring[] s\n";
            let layout = Registry::parse("p/T", text, Dialect::Ros1).expect("parse").compile("p/T", None).expect("compile");
            let _ = decode_ros1(&layout, &data, &Limits::DEFAULT);
        }

        #[test]
        fn msgdef_parser_never_panics(text in "[a-z0-9_/\\[\\]<=# \n=:-]{0,200}") {
            if let Ok(reg) = Registry::parse("a/B", &text, Dialect::Ros2) {
                let _ = reg.compile("a/B", None);
            }
        }

        #[test]
        fn json_never_panics(data in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = serde_json::from_slice::<Value>(&data);
        }
    }
}
