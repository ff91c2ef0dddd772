//! MAVLink framing: a resynchronising byte-stream parser and a MAVLink 2 encoder.
//!
//! The parser accepts MAVLink 2 (and MAVLink 1, so that a pymavlink or MAVProxy peer that starts in
//! v1 is still heard) frames anywhere in the input. Garbage between frames is skipped; a candidate
//! with a bad CRC, unsupported incompatibility flags or an unparsable payload is counted as bad and
//! the search resumes one byte after its start marker, so a real frame hidden behind a truncated
//! one is not lost. A frame with a valid CRC but an unknown message id is skipped whole. Over UDP
//! each datagram is parsed on its own ([`FrameParser::finish`] drops a truncated tail); over TCP
//! the parser keeps the partial frame until the next read. Without a signing key signatures are
//! skipped, not verified; with one ([`FrameParser::with_signing`]) every CRC-valid frame must pass
//! [`VehicleSigning::verify`] or it is returned as [`Parsed::Unauthenticated`], never decoded.

use std::sync::Arc;

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

use crate::signing::VehicleSigning;

use wingman_common::mavframe::{frame_len, FrameLen, STX_V1, STX_V2, V1_HEADER, V2_HEADER};
const COMMAND_LONG_ID: u32 = 76;
const COMMAND_ACK_ID: u32 = 77;
const COMMAND_ACK_EXTRA_CRC: u8 = 143;
/// More than this many buffered bytes without a frame means the peer sends junk: keep the tail.
const MAX_BUFFER: usize = 4096;

/// What the parser found in the input.
#[derive(Debug)]
pub enum Parsed {
    Message(MavHeader, Box<MavMessage>),
    /// A CRC-valid frame whose message id this dialect does not know.
    Unknown(u32),
    /// A CRC-valid COMMAND_LONG whose command id is not in the dialect's MAV_CMD enum (it still
    /// deserves a COMMAND_ACK MAV_RESULT_UNSUPPORTED).
    UnknownCommand {
        target_system: u8,
        target_component: u8,
        command: u16,
    },
    /// A candidate frame that failed its checks (bad CRC, truncated, undecodable).
    Bad,
    /// A CRC-valid frame refused by signing (unsigned, wrong key, replayed or stale); not
    /// decoded. Only with a signing key.
    Unauthenticated {
        sys_id: u8,
        msg_id: u32,
        reason: &'static str,
    },
}

impl Parsed {
    /// A CRC-valid frame that passed signing (or no key is set): anything but `Bad` and
    /// `Unauthenticated`.
    pub fn is_authenticated(&self) -> bool {
        !matches!(self, Parsed::Bad | Parsed::Unauthenticated { .. })
    }
}

/// Incremental parser for one byte stream (one TCP connection, or one UDP datagram at a time).
#[derive(Debug, Default)]
pub struct FrameParser {
    buf: Vec<u8>,
    signing: Option<Arc<VehicleSigning>>,
}

impl FrameParser {
    pub fn new() -> Self {
        Self::default()
    }

    /// A parser that verifies every frame with `signing` (none: signatures are not checked).
    pub fn with_signing(signing: Option<Arc<VehicleSigning>>) -> Self {
        Self {
            buf: Vec::new(),
            signing,
        }
    }

    /// Bytes held back waiting for the rest of a frame (less than one frame).
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Appends `bytes` and appends every complete frame found to `out`.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<Parsed>) {
        self.buf.extend_from_slice(bytes);
        let mut pos = 0;
        loop {
            let Some(off) = self.buf[pos..]
                .iter()
                .position(|&b| b == STX_V2 || b == STX_V1)
            else {
                pos = self.buf.len();
                break;
            };
            pos += off;
            match decode_at(&self.buf[pos..], self.signing.as_deref()) {
                Decode::NeedMore => break,
                Decode::Reject => {
                    out.push(Parsed::Bad);
                    pos += 1;
                }
                Decode::Frame(len, parsed) => {
                    out.push(parsed);
                    pos += len;
                }
            }
        }
        self.buf.drain(..pos);
        if self.buf.len() > MAX_BUFFER {
            // Cannot happen with a sane length byte (max frame 280 B); defensive against bugs.
            let cut = self.buf.len() - MAX_BUFFER;
            self.buf.drain(..cut);
        }
    }

    /// Ends a datagram: a buffered partial frame is truncated, counted bad, and retried byte by
    /// byte for frames hidden inside it.
    pub fn finish(&mut self, out: &mut Vec<Parsed>) {
        while !self.buf.is_empty() {
            if self.buf[0] == STX_V1 || self.buf[0] == STX_V2 {
                out.push(Parsed::Bad);
            }
            let rest = self.buf.split_off(1);
            self.buf.clear();
            self.push(&rest, out);
        }
    }
}

enum Decode {
    NeedMore,
    Reject,
    Frame(usize, Parsed),
}

fn decode_at(b: &[u8], signing: Option<&VehicleSigning>) -> Decode {
    let v2 = b[0] == STX_V2;
    let header = if v2 { V2_HEADER } else { V1_HEADER };
    let total = match frame_len(b) {
        FrameLen::NeedMore => return Decode::NeedMore,
        FrameLen::Invalid => return Decode::Reject,
        FrameLen::Len(n) => n,
    };
    let payload_len = usize::from(b[1]);
    if b.len() < total {
        return Decode::NeedMore;
    }
    let (msg_id, sys, comp, seq) = if v2 {
        (
            u32::from(b[7]) | (u32::from(b[8]) << 8) | (u32::from(b[9]) << 16),
            b[5],
            b[6],
            b[4],
        )
    } else {
        (u32::from(b[5]), b[3], b[4], b[2])
    };
    let crc_end = header + payload_len;
    let crc = u16::from_le_bytes([b[crc_end], b[crc_end + 1]]);
    let extra = MavMessage::extra_crc(msg_id);
    if mavlink::calculate_crc(&b[1..crc_end], extra) != crc {
        return Decode::Reject;
    }
    if let Some(Err(reason)) = signing.map(|s| s.verify(&b[..total])) {
        let bad = Parsed::Unauthenticated {
            sys_id: sys,
            msg_id,
            reason,
        };
        return Decode::Frame(total, bad);
    }
    let version = if v2 {
        MavlinkVersion::V2
    } else {
        MavlinkVersion::V1
    };
    let header_out = MavHeader {
        system_id: u32::from(sys),
        component_id: comp,
        sequence: seq,
    };
    match MavMessage::parse(version, msg_id, &b[header..crc_end]) {
        Ok(msg) => Decode::Frame(total, Parsed::Message(header_out, Box::new(msg))),
        Err(mavlink::error::ParserError::UnknownMessage { id }) => {
            Decode::Frame(total, Parsed::Unknown(id))
        }
        Err(mavlink::error::ParserError::InvalidEnum { .. }) if msg_id == COMMAND_LONG_ID => {
            // Zero-extend the (possibly trimmed) payload: command u16 at 28, targets at 30, 31.
            let mut p = [0u8; 33];
            let payload = &b[header..crc_end];
            let n = payload.len().min(p.len());
            p[..n].copy_from_slice(&payload[..n]);
            Decode::Frame(
                total,
                Parsed::UnknownCommand {
                    target_system: p[30],
                    target_component: p[31],
                    command: u16::from_le_bytes([p[28], p[29]]),
                },
            )
        }
        Err(_) => Decode::Reject,
    }
}

/// Encodes `msg` as one MAVLink 2 frame from (`sys_id`, component 1) with sequence `seq`.
pub fn encode(sys_id: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(sys_id),
        component_id: 1,
        sequence: seq,
    };
    let mut out = Vec::with_capacity(64);
    // Writing into a Vec cannot fail.
    if mavlink::write_v2_msg(&mut out, header, msg).is_err() {
        out.clear();
    }
    out
}

/// A COMMAND_ACK frame for a raw command id that the MAV_CMD enum cannot represent.
pub fn encode_raw_ack(sys_id: u8, seq: u8, command: u16, result: u8) -> Vec<u8> {
    let [c0, c1] = command.to_le_bytes();
    let id = COMMAND_ACK_ID.to_le_bytes();
    let mut f = vec![
        STX_V2, 3, 0, 0, seq, sys_id, 1, id[0], id[1], id[2], c0, c1, result,
    ];
    let crc = mavlink::calculate_crc(&f[1..], COMMAND_ACK_EXTRA_CRC);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA};

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 2,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn count(out: &[Parsed]) -> (usize, usize) {
        let good = out
            .iter()
            .filter(|p| matches!(p, Parsed::Message(..)))
            .count();
        let bad = out.iter().filter(|p| matches!(p, Parsed::Bad)).count();
        (good, bad)
    }

    #[test]
    fn garbage_truncated_and_bad_crc_are_skipped() {
        let f = encode(7, 0, &hb());
        let mut bytes = vec![0x00, 0xFD, 0x13, 0x37];
        bytes.extend_from_slice(&f[..f.len() - 3]); // truncated
        bytes.extend_from_slice(&f);
        let mut bad_crc = f.clone();
        let n = bad_crc.len();
        bad_crc[n - 1] ^= 0xFF;
        bytes.extend_from_slice(&bad_crc);
        bytes.extend_from_slice(&f);
        let mut p = FrameParser::new();
        let mut out = Vec::new();
        p.push(&bytes, &mut out);
        p.finish(&mut out);
        let (good, bad) = count(&out);
        assert_eq!(good, 2);
        assert!(bad >= 2);
    }

    #[test]
    fn frames_split_across_reads() {
        let f = encode(7, 0, &hb());
        let mut stream = f.clone();
        stream.extend_from_slice(&f);
        let mut p = FrameParser::new();
        let mut out = Vec::new();
        for chunk in stream.chunks(5) {
            p.push(chunk, &mut out);
        }
        assert_eq!(count(&out), (2, 0));
    }
}
