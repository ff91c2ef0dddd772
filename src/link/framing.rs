//! MAVLink framing, in one place: the [`Decoder`] finds frames in a byte stream or a datagram
//! (MAVLink 1 and 2 in), skipping garbage, bad CRCs, truncated frames and unknown message ids
//! without losing the frames that follow; the [`Encoder`] writes MAVLink 2 with the companion's
//! identity and a per-link sequence number; [`Signing`] signs outgoing and verifies incoming
//! MAVLink 2 frames (`mav2-message-signing`) when a key is configured. Without a key, signed
//! frames are accepted unverified.

use std::sync::Arc;

use mavlink::dialects::common::MavMessage;
use mavlink::{
    MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, SigningConfig, SigningData,
};

use wingman_common::mavframe::{
    IFLAG_SIGNED, SIGNATURE_LEN as V2_SIGNATURE, STX_V1, STX_V2, V1_HEADER, V2_HEADER,
};

/// One valid, decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub version: MavlinkVersion,
    pub sequence: u8,
    pub sys_id: u8,
    pub comp_id: u8,
    pub msg_id: u32,
    pub msg: MavMessage,
    /// The frame's bytes exactly as received (for the tlog).
    pub raw: Vec<u8>,
}

/// Why bytes were discarded.
#[derive(Debug, Clone, PartialEq)]
pub enum DiscardKind {
    /// Bytes that start no frame.
    Garbage,
    /// A frame-shaped candidate whose checksum did not match.
    BadCrc { msg_id: u32, claimed_sys_id: u8 },
    /// A candidate with a message id the dialect does not know (CRC cannot be checked).
    UnknownId { msg_id: u32, claimed_sys_id: u8 },
    /// A frame cut off by the end of a datagram.
    Truncated,
    /// A frame with a valid CRC whose payload does not decode (e.g. a bad enum value).
    Malformed {
        msg_id: u32,
        sys_id: u8,
        error: String,
    },
    /// A frame that fails MAVLink 2 signing (unsigned, bad signature or replayed timestamp).
    Unauthenticated {
        msg_id: u32,
        sys_id: u8,
        reason: &'static str,
    },
}

/// A run of discarded bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Discard {
    pub kind: DiscardKind,
    pub bytes: usize,
}

impl std::fmt::Display for Discard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.bytes;
        match &self.kind {
            DiscardKind::Garbage => write!(f, "discarded {n} garbage bytes"),
            DiscardKind::BadCrc {
                msg_id,
                claimed_sys_id,
            } => write!(
                f,
                "discarded {n} bytes: bad CRC on a frame claiming msg id {msg_id} from sys id {claimed_sys_id}"
            ),
            DiscardKind::UnknownId {
                msg_id,
                claimed_sys_id,
            } => write!(
                f,
                "discarded {n} bytes: unknown msg id {msg_id} (claimed sys id {claimed_sys_id})"
            ),
            DiscardKind::Truncated => write!(f, "discarded {n} bytes: truncated frame"),
            DiscardKind::Malformed {
                msg_id,
                sys_id,
                error,
            } => write!(
                f,
                "discarded {n} bytes: msg id {msg_id} from sys id {sys_id} does not decode: {error}"
            ),
            DiscardKind::Unauthenticated {
                msg_id,
                sys_id,
                reason,
            } => write!(
                f,
                "discarded {n} bytes: msg id {msg_id} from sys id {sys_id} rejected by signing: {reason}"
            ),
        }
    }
}

/// What the decoder produced.
#[derive(Debug, Clone)]
pub enum Decoded {
    Frame(Box<Frame>),
    Discard(Discard),
}

enum Candidate {
    /// Not enough bytes yet.
    Need,
    /// Not a frame here; skip one byte.
    Skip(DiscardKind),
    /// A frame of this length whose payload does not decode: skip the whole frame.
    Malformed(DiscardKind, usize),
    /// A valid frame of this length.
    Frame(Box<Frame>, usize),
}

fn is_known(msg_id: u32) -> bool {
    MavMessage::default_message_from_id(msg_id).is_some()
}

fn crc(data: &[u8], extra: u8) -> u16 {
    mavlink::calculate_crc(data, extra)
}

fn try_frame(b: &[u8]) -> Candidate {
    let v2 = b[0] == STX_V2;
    let header = if v2 { V2_HEADER } else { V1_HEADER };
    if b.len() < header {
        return Candidate::Need;
    }
    let len = b[1] as usize;
    let (incompat, seq, sys, comp, msg_id) = if v2 {
        let id = u32::from(b[7]) | u32::from(b[8]) << 8 | u32::from(b[9]) << 16;
        (b[2], b[4], b[5], b[6], id)
    } else {
        (0, b[2], b[3], b[4], u32::from(b[5]))
    };
    if incompat & !IFLAG_SIGNED != 0 {
        return Candidate::Skip(DiscardKind::Garbage);
    }
    let sig = if incompat & IFLAG_SIGNED != 0 {
        V2_SIGNATURE
    } else {
        0
    };
    let total = header + len + 2 + sig;
    if !is_known(msg_id) {
        // Skip the whole frame only if it is followed by another frame (or by nothing yet):
        // otherwise it may be garbage hiding a real frame, so step one byte.
        let plausible = b.len() <= total || b[total] == STX_V1 || b[total] == STX_V2;
        if b.len() < total {
            return Candidate::Need;
        }
        let kind = DiscardKind::UnknownId {
            msg_id,
            claimed_sys_id: sys,
        };
        return if plausible {
            Candidate::Malformed(kind, total)
        } else {
            Candidate::Skip(kind)
        };
    }
    if b.len() < total {
        return Candidate::Need;
    }
    let want = crc(&b[1..header + len], MavMessage::extra_crc(msg_id));
    let got = u16::from_le_bytes([b[header + len], b[header + len + 1]]);
    if want != got {
        return Candidate::Skip(DiscardKind::BadCrc {
            msg_id,
            claimed_sys_id: sys,
        });
    }
    let version = if v2 {
        MavlinkVersion::V2
    } else {
        MavlinkVersion::V1
    };
    match MavMessage::parse(version, msg_id, &b[header..header + len]) {
        Ok(msg) => Candidate::Frame(
            Box::new(Frame {
                version,
                sequence: seq,
                sys_id: sys,
                comp_id: comp,
                msg_id,
                msg,
                raw: b[..total].to_vec(),
            }),
            total,
        ),
        Err(e) => Candidate::Malformed(
            DiscardKind::Malformed {
                msg_id,
                sys_id: sys,
                error: e.to_string(),
            },
            total,
        ),
    }
}

/// A resynchronising MAVLink frame decoder.
#[derive(Debug, Default)]
pub struct Decoder {
    buf: Vec<u8>,
}

impl Decoder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Bytes held back waiting for the rest of a frame.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Decode one datagram on its own (frames never span datagrams).
    pub fn datagram(data: &[u8]) -> Vec<Decoded> {
        let mut d = Decoder::new();
        d.push(data, true)
    }

    /// Append stream bytes and return everything decodable. With `end` the input is complete
    /// (end of a datagram): an unfinished frame is then discarded as truncated.
    pub fn push(&mut self, data: &[u8], end: bool) -> Vec<Decoded> {
        self.buf.extend_from_slice(data);
        let mut out = Vec::new();
        let mut skip: Option<(usize, DiscardKind)> = None;
        let flush = |skip: &mut Option<(usize, DiscardKind)>, at: usize, out: &mut Vec<Decoded>| {
            if let Some((start, kind)) = skip.take() {
                out.push(Decoded::Discard(Discard {
                    kind,
                    bytes: at - start,
                }));
            }
        };
        let mark =
            |skip: &mut Option<(usize, DiscardKind)>, at: usize, kind: DiscardKind| match skip {
                None => *skip = Some((at, kind)),
                Some((_, k)) if *k == DiscardKind::Garbage && kind != DiscardKind::Garbage => {
                    *k = kind
                }
                Some(_) => {}
            };
        let mut i = 0;
        while i < self.buf.len() {
            let b = self.buf[i];
            if b != STX_V1 && b != STX_V2 {
                mark(&mut skip, i, DiscardKind::Garbage);
                i += 1;
                continue;
            }
            match try_frame(&self.buf[i..]) {
                Candidate::Need if end => {
                    mark(&mut skip, i, DiscardKind::Truncated);
                    i += 1;
                }
                Candidate::Need => break,
                Candidate::Skip(kind) => {
                    mark(&mut skip, i, kind);
                    i += 1;
                }
                Candidate::Malformed(kind, n) => {
                    flush(&mut skip, i, &mut out);
                    out.push(Decoded::Discard(Discard { kind, bytes: n }));
                    i += n;
                }
                Candidate::Frame(f, n) => {
                    flush(&mut skip, i, &mut out);
                    out.push(Decoded::Frame(f));
                    i += n;
                }
            }
        }
        flush(&mut skip, i, &mut out);
        self.buf.drain(..i);
        out
    }
}

/// MAVLink 2 signing state of one link: secret key, link id, and the replay-protection
/// timestamps of every stream heard.
pub struct Signing {
    data: SigningData,
    allow_unsigned_in: bool,
}

impl std::fmt::Debug for Signing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Signing")
            .field("allow_unsigned_in", &self.allow_unsigned_in)
            .finish_non_exhaustive()
    }
}

impl Signing {
    /// Sign everything sent; accept only correctly signed frames unless `allow_unsigned_in`.
    pub fn new(secret_key: [u8; 32], link_id: u8, allow_unsigned_in: bool) -> Self {
        Self {
            data: SigningData::from_config(SigningConfig::new(
                secret_key,
                link_id,
                true,
                allow_unsigned_in,
            )),
            allow_unsigned_in,
        }
    }

    /// Check a received frame.
    pub fn verify(&self, f: &Frame) -> Result<(), &'static str> {
        if f.version == MavlinkVersion::V1 {
            return if self.allow_unsigned_in {
                Ok(())
            } else {
                Err("unsigned MAVLink 1 frame")
            };
        }
        let mut raw = MAVLinkV2MessageRaw::new();
        let Some(dst) = raw.as_mut_slice().get_mut(..f.raw.len()) else {
            return Err("frame too long");
        };
        dst.copy_from_slice(&f.raw);
        let signed = raw.incompatibility_flags() & IFLAG_SIGNED != 0;
        match (self.data.verify_signature(&raw), signed) {
            (true, _) => Ok(()),
            (false, true) => Err("bad signature or replayed timestamp"),
            (false, false) => Err("unsigned frame"),
        }
    }

    /// The frame as a discard, for reporting.
    pub fn reject(f: &Frame, reason: &'static str) -> Discard {
        Discard {
            kind: DiscardKind::Unauthenticated {
                msg_id: f.msg_id,
                sys_id: f.sys_id,
                reason,
            },
            bytes: f.raw.len(),
        }
    }

    fn sign(&self, header: MavHeader, msg: &MavMessage) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        self.data.sign_message(&mut raw);
        raw.raw_bytes().to_vec()
    }
}

/// MAVLink 2 encoder for one link: the companion's identity and the link's sequence number.
#[derive(Debug, Clone)]
pub struct Encoder {
    sys_id: u8,
    comp_id: u8,
    seq: u8,
    signing: Option<Arc<Signing>>,
}

impl Encoder {
    pub fn new(sys_id: u8, comp_id: u8) -> Self {
        Self {
            sys_id,
            comp_id,
            seq: 0,
            signing: None,
        }
    }

    /// Sign every frame with the link's signing state.
    pub fn with_signing(mut self, signing: Option<Arc<Signing>>) -> Self {
        self.signing = signing;
        self
    }

    /// One MAVLink 2 frame, signed if the link has a key.
    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: u32::from(self.sys_id),
            component_id: self.comp_id,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        match &self.signing {
            Some(s) => s.sign(header, msg),
            None => encode_v2(header, msg),
        }
    }
}

/// A MAVLink 2 frame with an explicit header (also for tests and fake vehicles).
pub fn encode_v2(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

/// A MAVLink 1 frame with an explicit header (for tests: MAVLink 1 is accepted in).
pub fn encode_v1(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut raw = mavlink::MAVLinkV1MessageRaw::new();
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{ATTITUDE_DATA, HEARTBEAT_DATA};

    fn hdr(sys: u8) -> MavHeader {
        MavHeader {
            system_id: u32::from(sys),
            component_id: 1,
            sequence: 7,
        }
    }

    fn att(roll: f32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 1234,
            roll,
            ..Default::default()
        })
    }

    fn frames(d: &[Decoded]) -> Vec<&Frame> {
        d.iter()
            .filter_map(|x| match x {
                Decoded::Frame(f) => Some(f.as_ref()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn v1_and_v2_in_one_datagram_with_garbage() {
        let mut bytes = vec![0x00, 0x11, STX_V2, 0x03];
        bytes.extend(encode_v2(hdr(1), &att(0.5)));
        bytes.extend([0xAA; 5]);
        bytes.extend(encode_v1(
            hdr(2),
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        ));
        let out = Decoder::datagram(&bytes);
        let f = frames(&out);
        assert_eq!(f.len(), 2);
        assert_eq!((f[0].sys_id, f[0].version), (1, MavlinkVersion::V2));
        assert_eq!((f[1].sys_id, f[1].version), (2, MavlinkVersion::V1));
        assert!(matches!(&f[0].msg, MavMessage::ATTITUDE(a) if a.roll == 0.5));
        let discards: usize = out
            .iter()
            .filter_map(|x| match x {
                Decoded::Discard(d) => Some(d.bytes),
                _ => None,
            })
            .sum();
        assert_eq!(discards, 4 + 5);
    }

    #[test]
    fn bad_crc_is_skipped_and_next_frame_kept() {
        let mut bad = encode_v2(hdr(1), &att(0.1));
        let n = bad.len();
        bad[n - 1] ^= 0xFF;
        let mut bytes = bad.clone();
        bytes.extend(encode_v2(hdr(1), &att(0.2)));
        let out = Decoder::datagram(&bytes);
        assert_eq!(frames(&out).len(), 1);
        assert!(out.iter().any(|x| matches!(x,
            Decoded::Discard(Discard { kind: DiscardKind::BadCrc { msg_id: 30, .. }, bytes }) if *bytes == n)));
    }

    #[test]
    fn stream_frames_span_reads_and_truncation_in_datagrams() {
        let mut bytes = Vec::new();
        for i in 0..5 {
            bytes.extend(encode_v2(hdr(1), &att(i as f32)));
        }
        let mut d = Decoder::new();
        let mut got = 0;
        for chunk in bytes.chunks(7) {
            got += frames(&d.push(chunk, false)).len();
        }
        assert_eq!(got, 5);
        assert_eq!(d.pending(), 0);
        // A datagram ending mid-frame: the complete frame before it survives.
        let one = encode_v2(hdr(1), &att(9.0));
        let mut dg = one.clone();
        dg.extend(&one[..10]);
        let out = Decoder::datagram(&dg);
        assert_eq!(frames(&out).len(), 1);
        assert!(out.iter().any(|x| matches!(
            x,
            Decoded::Discard(Discard {
                kind: DiscardKind::Truncated,
                ..
            })
        )));
    }

    #[test]
    fn unknown_id_skipped_without_losing_the_next_frame() {
        // A frame with a message id the common dialect lacks (ArduPilot's AHRS = 163).
        let payload = [1u8, 2, 3, 4];
        let mut unk = vec![STX_V2, payload.len() as u8, 0, 0, 0, 1, 1, 163, 0, 0];
        unk.extend(payload);
        unk.extend([0x12, 0x34]);
        let mut bytes = unk;
        bytes.extend(encode_v2(hdr(1), &att(0.3)));
        let out = Decoder::datagram(&bytes);
        assert_eq!(frames(&out).len(), 1);
        assert!(out.iter().any(|x| matches!(
            x,
            Decoded::Discard(Discard {
                kind: DiscardKind::UnknownId { msg_id: 163, .. },
                bytes: 16
            })
        )));
    }

    #[test]
    fn signing_round_trip_and_rejections() {
        let key = [7u8; 32];
        let tx = Arc::new(Signing::new(key, 1, false));
        let mut e = Encoder::new(9, 1).with_signing(Some(tx));
        let bytes = e.encode(&att(0.4));
        let out = Decoder::datagram(&bytes);
        let f = frames(&out)[0].clone();
        assert_eq!(f.raw.len(), bytes.len());
        assert!(matches!(&f.msg, MavMessage::ATTITUDE(a) if a.roll == 0.4));
        let rx = Signing::new(key, 0, false);
        assert_eq!(rx.verify(&f), Ok(()));
        assert_eq!(
            rx.verify(&f),
            Err("bad signature or replayed timestamp"),
            "replay"
        );
        let other = Signing::new([8u8; 32], 0, false);
        assert!(other.verify(&f).is_err());
        let unsigned = Decoder::datagram(&encode_v2(hdr(1), &att(0.1)));
        let u = frames(&unsigned)[0].clone();
        assert_eq!(rx.verify(&u), Err("unsigned frame"));
        assert_eq!(Signing::new(key, 0, true).verify(&u), Ok(()));
        let v1 = Decoder::datagram(&encode_v1(hdr(1), &att(0.1)));
        assert!(rx.verify(frames(&v1)[0]).is_err());
        assert!(Signing::reject(&u, "unsigned frame")
            .to_string()
            .contains("signing"));
    }

    #[test]
    fn encoder_counts_sequence_and_sets_identity() {
        let mut e = Encoder::new(250, 191);
        let a = e.encode(&att(0.0));
        let b = e.encode(&att(0.0));
        let fa = Decoder::datagram(&a);
        let fb = Decoder::datagram(&b);
        let (fa, fb) = (frames(&fa)[0], frames(&fb)[0]);
        assert_eq!((fa.sys_id, fa.comp_id, fa.sequence), (250, 191, 0));
        assert_eq!(fb.sequence, 1);
        assert_eq!(fa.raw, a);
    }
}
