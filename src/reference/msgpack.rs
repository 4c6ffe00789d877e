//! The MessagePack subset that flax checkpoints use, read and written byte for byte as Python's
//! `msgpack.packb` writes it: the smallest encoding of every integer, string, binary, array, map
//! and extension, so a tree read and written back gives the same file.

use anyhow::{bail, ensure, Context, Result};

#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Nil,
    Bool(bool),
    /// Every integer that fits an i64 (all a checkpoint holds).
    Int(i64),
    Float(f64),
    Str(String),
    Bin(Vec<u8>),
    Array(Vec<Value>),
    /// Entries in file order: flax writes a dict's keys in their Python order.
    Map(Vec<(Value, Value)>),
    Ext(i8, Vec<u8>),
}

impl Value {
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The value under a string key of a map.
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Map(entries) => entries
                .iter()
                .find(|(k, _)| k.as_str() == Some(key))
                .map(|(_, v)| v),
            _ => None,
        }
    }
}

pub fn decode(bytes: &[u8]) -> Result<Value> {
    let mut reader = Reader { bytes, at: 0 };
    let value = reader.value(0)?;
    ensure!(
        reader.at == bytes.len(),
        "{} trailing bytes after the MessagePack value",
        bytes.len() - reader.at
    );
    Ok(value)
}

pub fn encode(value: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    write(value, &mut out);
    out
}

/// Nesting beyond this is not a checkpoint (and would overflow the stack).
const MAX_DEPTH: usize = 256;

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end = end.with_context(|| {
            format!(
                "truncated MessagePack: {n} bytes wanted at offset {} of {}",
                self.at,
                self.bytes.len()
            )
        })?;
        let slice = &self.bytes[self.at..end];
        self.at = end;
        Ok(slice)
    }

    fn uint(&mut self, width: usize) -> Result<u64> {
        Ok(self
            .take(width)?
            .iter()
            .fold(0u64, |acc, &b| (acc << 8) | b as u64))
    }

    fn value(&mut self, depth: usize) -> Result<Value> {
        ensure!(
            depth < MAX_DEPTH,
            "MessagePack nested deeper than {MAX_DEPTH}"
        );
        let offset = self.at;
        let tag = self.take(1)?[0];
        Ok(match tag {
            0x00..=0x7f => Value::Int(tag as i64),
            0x80..=0x8f => self.map((tag & 0x0f) as usize, depth)?,
            0x90..=0x9f => self.array((tag & 0x0f) as usize, depth)?,
            0xa0..=0xbf => self.string((tag & 0x1f) as usize)?,
            0xc0 => Value::Nil,
            0xc2 => Value::Bool(false),
            0xc3 => Value::Bool(true),
            0xc4..=0xc6 => {
                let n = self.uint(1 << (tag - 0xc4))? as usize;
                Value::Bin(self.take(n)?.to_vec())
            }
            0xc7..=0xc9 => {
                let n = self.uint(1 << (tag - 0xc7))? as usize;
                self.ext(n)?
            }
            0xca => Value::Float(f32::from_bits(self.uint(4)? as u32) as f64),
            0xcb => Value::Float(f64::from_bits(self.uint(8)?)),
            0xcc..=0xcf => {
                let v = self.uint(1 << (tag - 0xcc))?;
                Value::Int(i64::try_from(v).context("a uint64 beyond i64 in MessagePack")?)
            }
            0xd0..=0xd3 => {
                let width = 1 << (tag - 0xd0);
                let v = self.uint(width)?;
                let shift = 64 - 8 * width as u32;
                Value::Int(((v << shift) as i64) >> shift)
            }
            0xd4..=0xd8 => self.ext(1 << (tag - 0xd4))?,
            0xd9..=0xdb => {
                let n = self.uint(1 << (tag - 0xd9))? as usize;
                self.string(n)?
            }
            0xdc | 0xdd => {
                let n = self.uint(if tag == 0xdc { 2 } else { 4 })? as usize;
                self.array(n, depth)?
            }
            0xde | 0xdf => {
                let n = self.uint(if tag == 0xde { 2 } else { 4 })? as usize;
                self.map(n, depth)?
            }
            0xe0..=0xff => Value::Int((tag as i8) as i64),
            other => bail!("MessagePack tag 0x{other:02x} at offset {offset} is not used by flax"),
        })
    }

    fn string(&mut self, n: usize) -> Result<Value> {
        let at = self.at;
        let bytes = self.take(n)?.to_vec();
        Ok(Value::Str(String::from_utf8(bytes).with_context(|| {
            format!("a MessagePack string at offset {at} is not UTF-8")
        })?))
    }

    fn ext(&mut self, n: usize) -> Result<Value> {
        let code = self.take(1)?[0] as i8;
        Ok(Value::Ext(code, self.take(n)?.to_vec()))
    }

    fn array(&mut self, n: usize, depth: usize) -> Result<Value> {
        // Each element takes at least one byte, which bounds a corrupt length.
        ensure!(
            n <= self.bytes.len() - self.at,
            "MessagePack array of {n} overruns the file"
        );
        (0..n)
            .map(|_| self.value(depth + 1))
            .collect::<Result<_>>()
            .map(Value::Array)
    }

    fn map(&mut self, n: usize, depth: usize) -> Result<Value> {
        ensure!(
            n <= self.bytes.len() - self.at,
            "MessagePack map of {n} overruns the file"
        );
        let mut entries = Vec::with_capacity(n);
        for _ in 0..n {
            let key = self.value(depth + 1)?;
            entries.push((key, self.value(depth + 1)?));
        }
        Ok(Value::Map(entries))
    }
}

fn write_len(out: &mut Vec<u8>, n: usize, tags: [u8; 3]) {
    if n < 1 << 8 && tags[0] != 0 {
        out.extend_from_slice(&[tags[0], n as u8]);
    } else if n < 1 << 16 {
        out.push(tags[1]);
        out.extend_from_slice(&(n as u16).to_be_bytes());
    } else {
        out.push(tags[2]);
        out.extend_from_slice(&(n as u32).to_be_bytes());
    }
}

fn write(value: &Value, out: &mut Vec<u8>) {
    match value {
        Value::Nil => out.push(0xc0),
        Value::Bool(b) => out.push(if *b { 0xc3 } else { 0xc2 }),
        Value::Int(v) => write_int(*v, out),
        Value::Float(v) => {
            out.push(0xcb);
            out.extend_from_slice(&v.to_bits().to_be_bytes());
        }
        Value::Str(s) => {
            if s.len() < 32 {
                out.push(0xa0 | s.len() as u8);
            } else {
                write_len(out, s.len(), [0xd9, 0xda, 0xdb]);
            }
            out.extend_from_slice(s.as_bytes());
        }
        Value::Bin(b) => {
            write_len(out, b.len(), [0xc4, 0xc5, 0xc6]);
            out.extend_from_slice(b);
        }
        Value::Array(items) => {
            if items.len() < 16 {
                out.push(0x90 | items.len() as u8);
            } else {
                write_len(out, items.len(), [0, 0xdc, 0xdd]);
            }
            items.iter().for_each(|v| write(v, out));
        }
        Value::Map(entries) => {
            if entries.len() < 16 {
                out.push(0x80 | entries.len() as u8);
            } else {
                write_len(out, entries.len(), [0, 0xde, 0xdf]);
            }
            for (k, v) in entries {
                write(k, out);
                write(v, out);
            }
        }
        Value::Ext(code, data) => {
            match data.len() {
                1 => out.push(0xd4),
                2 => out.push(0xd5),
                4 => out.push(0xd6),
                8 => out.push(0xd7),
                16 => out.push(0xd8),
                n => write_len(out, n, [0xc7, 0xc8, 0xc9]),
            }
            out.push(*code as u8);
            out.extend_from_slice(data);
        }
    }
}

fn write_int(v: i64, out: &mut Vec<u8>) {
    match v {
        0..=0x7f => out.push(v as u8),
        -32..=-1 => out.push(v as i8 as u8),
        0x80..=0xff => out.extend_from_slice(&[0xcc, v as u8]),
        0x100..=0xffff => {
            out.push(0xcd);
            out.extend_from_slice(&(v as u16).to_be_bytes());
        }
        0x1_0000..=0xffff_ffff => {
            out.push(0xce);
            out.extend_from_slice(&(v as u32).to_be_bytes());
        }
        -0x80..=-33 => out.extend_from_slice(&[0xd0, v as i8 as u8]),
        -0x8000..=-0x81 => {
            out.push(0xd1);
            out.extend_from_slice(&(v as i16).to_be_bytes());
        }
        -0x8000_0000..=-0x8001 => {
            out.push(0xd2);
            out.extend_from_slice(&(v as i32).to_be_bytes());
        }
        v if v > 0 => {
            out.push(0xcf);
            out.extend_from_slice(&(v as u64).to_be_bytes());
        }
        v => {
            out.push(0xd3);
            out.extend_from_slice(&v.to_be_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_encoding_reads_back_to_itself() {
        let value = Value::Map(vec![
            (Value::Str("ints".into()), {
                let ints = [
                    0,
                    1,
                    127,
                    128,
                    255,
                    256,
                    65_535,
                    65_536,
                    1 << 40,
                    -1,
                    -32,
                    -33,
                ];
                let more = [-128, -129, -32_768, -32_769, i64::MIN, i64::MAX];
                Value::Array(ints.iter().chain(&more).map(|&v| Value::Int(v)).collect())
            }),
            (Value::Str("s".repeat(40)), Value::Bin(vec![7; 300])),
            (Value::Str("f".into()), Value::Float(-0.5)),
            (Value::Str("e".into()), Value::Ext(1, vec![1, 2, 3, 4])),
            (Value::Str("e3".into()), Value::Ext(3, vec![9; 3])),
            (Value::Str("n".into()), Value::Nil),
            (Value::Str("empty".into()), Value::Map(vec![])),
            (
                Value::Str("long".into()),
                Value::Array((0..20).map(Value::Int).collect()),
            ),
        ]);
        let bytes = encode(&value);
        assert_eq!(decode(&bytes).unwrap(), value);
    }

    #[test]
    fn integers_take_python_msgpacks_smallest_encoding() {
        // msgpack.packb(v) for each v, as Python writes them.
        let cases: [(i64, &[u8]); 7] = [
            (5, &[0x05]),
            (-3, &[0xfd]),
            (200, &[0xcc, 200]),
            (-100, &[0xd0, 0x9c]),
            (70_000, &[0xce, 0x00, 0x01, 0x11, 0x70]),
            (-40_000, &[0xd2, 0xff, 0xff, 0x63, 0xc0]),
            (1 << 33, &[0xcf, 0, 0, 0, 2, 0, 0, 0, 0]),
        ];
        for (v, bytes) in cases {
            assert_eq!(encode(&Value::Int(v)), bytes, "{v}");
        }
    }

    #[test]
    fn truncated_and_corrupt_input_is_an_error_not_a_panic() {
        let bytes = encode(&Value::Array(vec![Value::Bin(vec![1; 100])]));
        for cut in 0..bytes.len() {
            assert!(decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        assert!(decode(&[0xdd, 0xff, 0xff, 0xff, 0xff]).is_err());
        assert!(decode(&[0xc1]).is_err());
    }
}
