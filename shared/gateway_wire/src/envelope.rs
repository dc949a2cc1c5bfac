//! What crosses the link between the PCs: a query with the one frame it names, and the answer.
//! Both are the bus's own message bytes (`bus::ipc::plain_bytes`) behind a short header; the
//! frame's pixels raw or LZ4-coded (lossless either way, `hosts.frames`). The times in the
//! messages are each PC's CLOCK_MONOTONIC, which the other PC does not share: the query
//! carries ages instead, and the receiving gateway turns them back into its own clock.

use bus::ipc::{plain_bytes, plain_from_bytes};
use bus::messages::{FRAME_BYTES, Frame, PerceptionRequest, PerceptionResponse};
use stack_config::FrameCoding;

/// The first bytes of every envelope: its kind and the layout's version.
const QUERY_MAGIC: [u8; 4] = *b"UGQ1";
const ANSWER_MAGIC: [u8; 4] = *b"UGA1";

/// Why bytes from the link are not an envelope.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvelopeError {
    #[error("{got} bytes, shorter than the {needs} of its header")]
    Short { got: usize, needs: usize },
    #[error("not a gateway {what} (its first bytes are {magic:?})")]
    NotAnEnvelope { what: &'static str, magic: [u8; 4] },
    #[error("the {what} is {got} bytes, not the {expected} of this build's message")]
    WrongLength {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("frame coding {0} is none of raw (0) or lz4 (1)")]
    UnknownCoding(u8),
    #[error("the frame's pixels do not decode: {0}")]
    Pixels(String),
    #[error("the frame carries {got} pixel bytes, not {expected}")]
    PixelCount { got: usize, expected: usize },
}

/// A query as the perception PC's gateway reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct Query {
    pub request: PerceptionRequest,
    /// How old the request was when the robot PC's gateway sent it, ns.
    pub request_age_ns: u64,
    /// The frame's header fields (its pixels apart) and how old it was when sent, ns.
    pub frame: FrameHeader,
    pub frame_age_ns: u64,
    pub coding: FrameCoding,
    /// The pixels as they crossed (coded).
    pub pixels: Vec<u8>,
}

/// A frame's header: everything but its pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameHeader {
    pub seq: u64,
    pub width: u32,
    pub height: u32,
    pub stride: u32,
    pub format: u32,
    pub origin: u32,
    pub data_len: u32,
}

impl FrameHeader {
    fn of(frame: &Frame) -> Self {
        Self {
            seq: frame.seq,
            width: frame.width,
            height: frame.height,
            stride: frame.stride,
            format: frame.format,
            origin: frame.origin,
            data_len: frame.data_len,
        }
    }
}

const fn coding_code(c: FrameCoding) -> u8 {
    match c {
        FrameCoding::Raw => 0,
        FrameCoding::Lz4 => 1,
    }
}

/// A fixed-layout writer and reader of little-endian fields.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], EnvelopeError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(EnvelopeError::Short {
                got: self.bytes.len(),
                needs: self.at.saturating_add(n),
            });
        };
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }

    fn u64(&mut self) -> Result<u64, EnvelopeError> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().unwrap_or_default()))
    }

    fn u32(&mut self) -> Result<u32, EnvelopeError> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes(b.try_into().unwrap_or_default()))
    }

    fn rest(&mut self) -> &'a [u8] {
        let out = &self.bytes[self.at..];
        self.at = self.bytes.len();
        out
    }
}

/// The query for the link: the request, the frame it names, and both ages at `now_ns` (the
/// robot PC's clock).
pub fn encode_query(
    request: &PerceptionRequest,
    frame: &Frame,
    now_ns: u64,
    coding: FrameCoding,
) -> Vec<u8> {
    let used = (frame.data_len as usize).min(FRAME_BYTES);
    let pixels = &frame.pixels[..used];
    let coded;
    let pixels = match coding {
        FrameCoding::Raw => pixels,
        FrameCoding::Lz4 => {
            coded = lz4_flex::block::compress(pixels);
            &coded[..]
        }
    };
    let request_bytes = plain_bytes(request);
    let h = FrameHeader::of(frame);
    let mut out = Vec::with_capacity(80 + request_bytes.len() + pixels.len());
    out.extend_from_slice(&QUERY_MAGIC);
    out.extend_from_slice(&now_ns.saturating_sub(request.sent_ns).to_le_bytes());
    out.extend_from_slice(&now_ns.saturating_sub(frame.capture_time_ns).to_le_bytes());
    out.extend_from_slice(&h.seq.to_le_bytes());
    for v in [h.width, h.height, h.stride, h.format, h.origin, h.data_len] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.push(coding_code(coding));
    out.extend_from_slice(&(request_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(request_bytes);
    out.extend_from_slice(pixels);
    out
}

/// A query from the link's bytes.
pub fn decode_query(bytes: &[u8]) -> Result<Query, EnvelopeError> {
    let mut r = Reader { bytes, at: 0 };
    let magic: [u8; 4] = r.take(4)?.try_into().unwrap_or_default();
    if magic != QUERY_MAGIC {
        return Err(EnvelopeError::NotAnEnvelope {
            what: "query",
            magic,
        });
    }
    let request_age_ns = r.u64()?;
    let frame_age_ns = r.u64()?;
    let seq = r.u64()?;
    let mut f = [0u32; 6];
    for v in &mut f {
        *v = r.u32()?;
    }
    let coding = match r.take(1)?[0] {
        0 => FrameCoding::Raw,
        1 => FrameCoding::Lz4,
        other => return Err(EnvelopeError::UnknownCoding(other)),
    };
    let request_len = r.u32()? as usize;
    let expected = size_of::<PerceptionRequest>();
    if request_len != expected {
        return Err(EnvelopeError::WrongLength {
            what: "request",
            got: request_len,
            expected,
        });
    }
    let request = plain_from_bytes::<PerceptionRequest>(r.take(request_len)?).ok_or(
        EnvelopeError::WrongLength {
            what: "request",
            got: request_len,
            expected,
        },
    )?;
    Ok(Query {
        request,
        request_age_ns,
        frame: FrameHeader {
            seq,
            width: f[0],
            height: f[1],
            stride: f[2],
            format: f[3],
            origin: f[4],
            data_len: f[5],
        },
        frame_age_ns,
        coding,
        pixels: r.rest().to_vec(),
    })
}

impl Query {
    /// Writes the frame into `frame` (a loaned sample: written in place), stamped as captured
    /// `frame_age_ns` before `now_ns` on this PC's clock. The header is written as it came:
    /// perception's intake judges it like any camera's.
    pub fn write_frame(&self, frame: &mut Frame, now_ns: u64) -> Result<(), EnvelopeError> {
        let h = self.frame;
        let used = h.data_len as usize;
        if used > FRAME_BYTES {
            return Err(EnvelopeError::PixelCount {
                got: used,
                expected: FRAME_BYTES,
            });
        }
        match self.coding {
            FrameCoding::Raw => {
                if self.pixels.len() != used {
                    return Err(EnvelopeError::PixelCount {
                        got: self.pixels.len(),
                        expected: used,
                    });
                }
                frame.pixels[..used].copy_from_slice(&self.pixels);
            }
            FrameCoding::Lz4 => {
                let n = lz4_flex::block::decompress_into(&self.pixels, &mut frame.pixels[..used])
                    .map_err(|e| EnvelopeError::Pixels(e.to_string()))?;
                if n != used {
                    return Err(EnvelopeError::PixelCount {
                        got: n,
                        expected: used,
                    });
                }
            }
        }
        frame.seq = h.seq;
        frame.capture_time_ns = now_ns.saturating_sub(self.frame_age_ns);
        frame.width = h.width;
        frame.height = h.height;
        frame.stride = h.stride;
        frame.format = h.format;
        frame.origin = h.origin;
        frame.data_len = h.data_len;
        Ok(())
    }

    /// The request as perception_proc on this PC is to get it: sent `request_age_ns` before
    /// `now_ns`, about exactly the frame written by [`Query::write_frame`] at `now_ns`.
    pub fn local_request(&self, now_ns: u64) -> PerceptionRequest {
        let mut request = self.request;
        request.sent_ns = now_ns.saturating_sub(self.request_age_ns);
        let captured = now_ns.saturating_sub(self.frame_age_ns);
        request.frame = bus::messages::FrameSelector {
            kind: bus::messages::FrameSelectorKind::NewestAfterTime.code(),
            value: captured.saturating_sub(1),
        };
        request
    }
}

/// The answer for the link.
pub fn encode_answer(response: &PerceptionResponse) -> Vec<u8> {
    let bytes = plain_bytes(response);
    let mut out = Vec::with_capacity(8 + bytes.len());
    out.extend_from_slice(&ANSWER_MAGIC);
    out.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(bytes);
    out
}

/// An answer from the link's bytes.
pub fn decode_answer(bytes: &[u8]) -> Result<PerceptionResponse, EnvelopeError> {
    let mut r = Reader { bytes, at: 0 };
    let magic: [u8; 4] = r.take(4)?.try_into().unwrap_or_default();
    if magic != ANSWER_MAGIC {
        return Err(EnvelopeError::NotAnEnvelope {
            what: "answer",
            magic,
        });
    }
    let len = r.u32()? as usize;
    let expected = size_of::<PerceptionResponse>();
    let body = r.rest();
    if len != expected || body.len() != expected {
        return Err(EnvelopeError::WrongLength {
            what: "answer",
            got: body.len(),
            expected,
        });
    }
    plain_from_bytes(body).ok_or(EnvelopeError::WrongLength {
        what: "answer",
        got: body.len(),
        expected,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::messages::{FRAME_WIDTH, FrameOrigin, FrameSelectorKind};

    fn frame(seq: u64, captured_ns: u64) -> Box<Frame> {
        let mut f: Box<Frame> = Frame::boxed_blank();
        f.set_header(seq, captured_ns, FrameOrigin::Camera);
        // A dark table with a bright strand: what the camera shows.
        for (i, p) in f.pixels.iter_mut().enumerate() {
            *p = if (i / 3) % FRAME_WIDTH as usize == 300 {
                220
            } else {
                (i % 7) as u8
            };
        }
        f
    }

    fn request(id: u64, sent_ns: u64) -> PerceptionRequest {
        PerceptionRequest {
            request_id: id,
            episode_id: 7,
            sent_ns,
            frame_wait_ms: 2000,
            frame: bus::messages::FrameSelector {
                kind: FrameSelectorKind::NewestAfterSeq.code(),
                value: 41,
            },
            ..Default::default()
        }
    }

    #[test]
    fn a_query_crosses_whole_in_either_coding_and_in_the_other_pc_s_clock() {
        let sent = frame(42, 1_000_000_000);
        for coding in [FrameCoding::Raw, FrameCoding::Lz4] {
            let bytes = encode_query(&request(5, 1_050_000_000), &sent, 1_100_000_000, coding);
            let q = decode_query(&bytes).expect("a query");
            assert_eq!(q.coding, coding);
            assert_eq!(
                (q.request_age_ns, q.frame_age_ns),
                (50_000_000, 100_000_000)
            );
            // The other PC's clock is elsewhere: 5 s on.
            let now = 5_000_000_000;
            let mut got: Box<Frame> = Frame::boxed_blank();
            q.write_frame(&mut got, now).expect("pixels");
            assert!(got.pixels[..] == sent.pixels[..], "lossless ({coding:?})");
            assert_eq!(got.seq, 42);
            assert_eq!(got.capture_time_ns, now - 100_000_000);
            got.validate_layout().expect("a frame perception takes");
            let local = q.local_request(now);
            assert_eq!(local.request_id, 5);
            assert_eq!(local.sent_ns, now - 50_000_000);
            assert_eq!(local.frame.admits(&got), Ok(true), "exactly that frame");
            let older = Frame {
                capture_time_ns: got.capture_time_ns - 1,
                ..*got
            };
            assert_eq!(local.frame.admits(&older), Ok(false));
        }
        let raw = encode_query(&request(5, 0), &sent, 1, FrameCoding::Raw).len();
        let lz4 = encode_query(&request(5, 0), &sent, 1, FrameCoding::Lz4).len();
        assert!(
            lz4 * 4 < raw,
            "a mostly dark frame codes small: {lz4} of {raw} bytes"
        );
    }

    #[test]
    fn an_answer_crosses_whole() {
        let response = PerceptionResponse {
            request_id: 9,
            frame_seq: 42,
            status: 3,
            ..Default::default()
        };
        let back = decode_answer(&encode_answer(&response)).expect("an answer");
        assert_eq!(back, response);
    }

    #[test]
    fn bytes_that_are_no_envelope_are_refused_with_the_reason() {
        let sent = frame(1, 10);
        let good = encode_query(&request(1, 5), &sent, 20, FrameCoding::Lz4);
        assert!(matches!(
            decode_query(&good[..30]),
            Err(EnvelopeError::Short { .. })
        ));
        assert!(matches!(
            decode_query(&encode_answer(&PerceptionResponse::default())),
            Err(EnvelopeError::NotAnEnvelope { what: "query", .. })
        ));
        let mut coding = good.clone();
        coding[52] = 9;
        assert_eq!(decode_query(&coding), Err(EnvelopeError::UnknownCoding(9)));
        // Pixels that do not decode, or decode short, never reach the frame stream.
        let mut cut = good.clone();
        cut.truncate(good.len() - 10);
        let q = decode_query(&cut).expect("a header");
        let mut f: Box<Frame> = Frame::boxed_blank();
        assert!(q.write_frame(&mut f, 0).is_err());
        let raw = encode_query(&request(1, 5), &sent, 20, FrameCoding::Raw);
        let q = decode_query(&raw[..raw.len() - 1]).expect("a header");
        assert!(matches!(
            q.write_frame(&mut f, 0),
            Err(EnvelopeError::PixelCount { .. })
        ));
        let mut answer = encode_answer(&PerceptionResponse::default());
        answer.pop();
        assert!(matches!(
            decode_answer(&answer),
            Err(EnvelopeError::WrongLength { .. })
        ));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
        #[test]
        fn no_bytes_make_the_decoders_panic(bytes in proptest::collection::vec(0u8..=255, 0..400)) {
            let _ = decode_answer(&bytes);
            if let Ok(q) = decode_query(&bytes) {
                let mut f: Box<Frame> = Frame::boxed_blank();
                let _ = q.write_frame(&mut f, 0);
            }
        }
    }
}
