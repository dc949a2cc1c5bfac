//! The fuzz tests' shared strategies (proptest): the runner's settings, floats as a peer may
//! send them, and the mutations of a byte stream (a datagram, a journal, a file).

use std::ops::Range;

use proptest::prelude::*;
use proptest::test_runner::Config;

/// What the long runs (`--ignored`) ask for.
pub const MILLION: u32 = 1_000_000;

/// `cases` cases, and no failure files written into the source tree (a failure prints its
/// input; the tests pin what they found as regression cases of their own).
pub fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

/// Floats as a peer might send them: mostly ordinary (in `ordinary`), then anything, then the
/// edge values (NaN, infinities, extremes, subnormals, signed zero).
pub fn wild_f64(ordinary: Range<f64>) -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => ordinary,
        2 => any::<f64>(),
        1 => prop::sample::select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            5e-324,
            -0.0,
            0.0,
        ]),
    ]
}

/// A message as a peer may have written it: any bytes.
pub fn from_bytes<T: bus::ipc::PlainData>(bytes: &[u8]) -> T {
    assert_eq!(bytes.len(), size_of::<T>());
    // SAFETY: `PlainData` promises every bit pattern is a valid T; the slice holds exactly
    // size_of::<T>() initialised bytes, and read_unaligned needs no alignment.
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
}

/// Byte spans of the number-like runs of `text`: a digit, or a minus sign before a digit,
/// then digits, signs, points and exponents.
pub fn number_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let is_num = |c: u8| c.is_ascii_digit() || b"+-.eE".contains(&c);
    let mut spans = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let starts = text[i].is_ascii_digit()
            || (text[i] == b'-' && text.get(i + 1).is_some_and(u8::is_ascii_digit));
        if starts {
            let start = i;
            while i < text.len() && is_num(text[i]) {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

/// Byte spans of the lines of `bytes`, each with its newline (the last may have none).
pub fn line_spans(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'\n' {
            spans.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < bytes.len() {
        spans.push((start, bytes.len()));
    }
    spans
}

/// One change to a byte stream. Positions are taken modulo the stream's length, so any
/// `usize` names a place.
#[derive(Debug, Clone)]
pub enum Mutation {
    Truncate(usize),
    FlipBit(usize, u8),
    SetByte(usize, u8),
    Insert(usize, Vec<u8>),
    Delete(usize, usize),
    /// `n` bytes from the position copied in after themselves.
    Duplicate(usize, usize),
    /// The `n`th number of the text replaced by the token.
    ReplaceNumber(usize, String),
    /// The `n`th line removed, duplicated, or ended with `\r\n`.
    DropLine(usize),
    DuplicateLine(usize),
    CrLf(usize),
}

/// Applies `m` to `bytes` (a change with nothing to act on leaves them as they are).
pub fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let n = bytes.len();
    let lines = || line_spans(bytes);
    match m {
        Mutation::Truncate(i) => bytes.truncate(i % (n + 1)),
        Mutation::FlipBit(i, b) if n > 0 => bytes[i % n] ^= 1 << (b % 8),
        Mutation::SetByte(i, b) if n > 0 => bytes[i % n] = *b,
        Mutation::Insert(i, b) => {
            let i = i % (n + 1);
            bytes.splice(i..i, b.iter().copied());
        }
        Mutation::Delete(i, len) if n > 0 => {
            let i = i % n;
            bytes.drain(i..(i + len).min(n));
        }
        Mutation::Duplicate(i, len) if n > 0 => {
            let i = i % n;
            let end = (i + len).min(n);
            let copy = bytes[i..end].to_vec();
            bytes.splice(end..end, copy);
        }
        Mutation::ReplaceNumber(i, token) => {
            let spans = number_spans(bytes);
            if !spans.is_empty() {
                let (s, e) = spans[i % spans.len()];
                bytes.splice(s..e, token.bytes());
            }
        }
        Mutation::DropLine(i) => {
            let lines = lines();
            if !lines.is_empty() {
                let (s, e) = lines[i % lines.len()];
                bytes.drain(s..e);
            }
        }
        Mutation::DuplicateLine(i) => {
            let lines = lines();
            if !lines.is_empty() {
                let (s, e) = lines[i % lines.len()];
                let copy = bytes[s..e].to_vec();
                bytes.splice(e..e, copy);
            }
        }
        Mutation::CrLf(i) => {
            let lines = lines();
            if !lines.is_empty() {
                let (_, e) = lines[i % lines.len()];
                if bytes[e - 1] == b'\n' {
                    bytes.insert(e - 1, b'\r');
                }
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_minus_sign_starts_a_number_only_before_a_digit() {
        let text = b"[-1.5e-3, 2, - x, -y, 7]";
        let spans: Vec<&[u8]> = number_spans(text)
            .into_iter()
            .map(|(s, e)| &text[s..e])
            .collect();
        assert_eq!(spans, [&b"-1.5e-3"[..], b"2", b"7"]);
    }

    #[test]
    fn mutations_act_where_they_say() {
        let mut b = b"a 12\nb 3\n".to_vec();
        apply(&mut b, &Mutation::ReplaceNumber(1, "x".into()));
        assert_eq!(b, b"a 12\nb x\n");
        apply(&mut b, &Mutation::DropLine(0));
        assert_eq!(b, b"b x\n");
        apply(&mut b, &Mutation::CrLf(0));
        assert_eq!(b, b"b x\r\n");
        apply(&mut b, &Mutation::Duplicate(0, 2));
        assert_eq!(b, b"b b x\r\n");
        let mut empty = Vec::new();
        apply(&mut empty, &Mutation::FlipBit(3, 1));
        assert!(empty.is_empty());
    }
}
