//! Reading a `.tlog`: records of an 8-byte big-endian Unix time in microseconds followed by one
//! raw MAVLink frame (v1 `0xFE` or v2 `0xFD`, as [`crate::link::tlog`] writes them). A record has
//! no length field, so the frame's own header gives its length; the frame itself is checked and
//! decoded by [`crate::link::framing::Decoder`]. A record that is cut off or does not start a
//! frame is an error naming its byte offset; a complete frame that does not decode (bad CRC, a
//! message id outside the common dialect, e.g. ArduPilot's own messages) is skipped and counted.

use crate::link::framing::{Decoded, Decoder, Discard, DiscardKind, Frame};

use super::FitError;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const STAMP: usize = 8;

/// One decoded record.
#[derive(Debug, Clone)]
pub struct Record {
    /// Byte offset of the record (its timestamp) in the file.
    pub offset: usize,
    /// When it was logged, µs since the Unix epoch.
    pub unix_us: u64,
    pub frame: Frame,
}

/// Everything in a tlog.
#[derive(Debug, Clone, Default)]
pub struct Tlog {
    pub records: Vec<Record>,
    /// Complete frames that did not decode, by offset.
    pub skipped: Vec<(usize, Discard)>,
}

impl Tlog {
    /// Frames skipped because their message id is not in the common dialect.
    pub fn skipped_unknown(&self) -> usize {
        self.skipped
            .iter()
            .filter(|(_, d)| matches!(d.kind, DiscardKind::UnknownId { .. }))
            .count()
    }
}

/// Split and decode a whole tlog.
pub fn parse(bytes: &[u8]) -> Result<Tlog, FitError> {
    let mut out = Tlog::default();
    let mut at = 0;
    let mut index = 0;
    while at < bytes.len() {
        let left = bytes.len() - at;
        let truncated = |need: usize, what: &'static str| FitError::Truncated {
            offset: at,
            record: index,
            what,
            need,
            have: left,
        };
        if left < STAMP + 1 {
            return Err(truncated(STAMP + 1, "a timestamp and a frame"));
        }
        let f = at + STAMP;
        let (header, v2) = match bytes[f] {
            STX_V1 => (6, false),
            STX_V2 => (10, true),
            found => {
                return Err(FitError::NotAFrame {
                    offset: f,
                    record: index,
                    record_offset: at,
                    found,
                })
            }
        };
        if left < STAMP + header {
            return Err(truncated(STAMP + header, "a frame header"));
        }
        let len = bytes[f + 1] as usize;
        let signature = if v2 && bytes[f + 2] & 0x01 != 0 {
            13
        } else {
            0
        };
        let total = header + len + 2 + signature;
        if left < STAMP + total {
            return Err(truncated(STAMP + total, "its frame"));
        }
        let mut stamp = [0u8; STAMP];
        stamp.copy_from_slice(&bytes[at..f]);
        let unix_us = u64::from_be_bytes(stamp);
        let raw = &bytes[f..f + total];
        let decoded = Decoder::datagram(raw);
        let single = decoded.len() == 1;
        let mut discard = None;
        for d in decoded {
            match d {
                Decoded::Frame(frame) if single && frame.raw.len() == total => {
                    out.records.push(Record {
                        offset: at,
                        unix_us,
                        frame: *frame,
                    });
                }
                Decoded::Discard(d) => {
                    discard.get_or_insert(d);
                }
                Decoded::Frame(_) => {}
            }
        }
        if !single || out.records.last().is_none_or(|r| r.offset != at) {
            out.skipped.push((
                at,
                discard.unwrap_or(Discard {
                    kind: DiscardKind::Garbage,
                    bytes: total,
                }),
            ));
        }
        at = f + total;
        index += 1;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::framing::encode_v2;
    use mavlink::dialects::common::{MavMessage, ATTITUDE_DATA};
    use mavlink::MavHeader;

    fn record(us: u64, roll: f32) -> Vec<u8> {
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        let m = MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 10,
            roll,
            ..ATTITUDE_DATA::default()
        });
        let mut r = us.to_be_bytes().to_vec();
        r.extend(encode_v2(h, &m));
        r
    }

    #[test]
    fn reads_records_and_skips_bad_crc() {
        let mut b = record(5, 0.1);
        let mut bad = record(6, 0.2);
        let n = bad.len();
        bad[n - 1] ^= 0xff;
        b.extend(&bad);
        b.extend(record(7, 0.3));
        let t = parse(&b).expect("parses");
        assert_eq!(t.records.len(), 2);
        assert_eq!(t.records[1].unix_us, 7);
        assert_eq!(t.records[1].offset, 2 * n);
        assert_eq!(t.skipped.len(), 1);
        assert_eq!(t.skipped[0].0, n);
        assert!(matches!(t.skipped[0].1.kind, DiscardKind::BadCrc { .. }));
    }

    #[test]
    fn truncation_and_garbage_name_the_offset() {
        let one = record(5, 0.1);
        let n = one.len();
        let mut b = one.clone();
        b.extend(&one[..n - 3]);
        let e = parse(&b).expect_err("truncated").to_string();
        assert!(e.contains(&format!("byte offset {n}")), "{e}");
        assert!(e.contains("truncated"), "{e}");
        let mut b = one.clone();
        b.extend(b"0123456789abcdef");
        let e = parse(&b).expect_err("garbage").to_string();
        assert!(e.contains(&format!("byte offset {}", n + 8)), "{e}");
        assert!(e.contains("0x38"), "{e}");
        // A short tail of fewer than 9 bytes.
        let mut b = one;
        b.extend([0u8; 4]);
        let e = parse(&b).expect_err("tail").to_string();
        assert!(e.contains(&format!("byte offset {n}")), "{e}");
        assert!(parse(&[]).expect("empty").records.is_empty());
    }
}
