//! MAVLink framing constants and the frame length from a header: what the companion's decoder,
//! the simulator's parser and the tests' tlog reader must agree on. Not a decoder (no CRC, no
//! messages): each side parses with the `mavlink` crate on top of this.

/// Start byte of a MAVLink 1 frame.
pub const STX_V1: u8 = 0xFE;
/// Start byte of a MAVLink 2 frame.
pub const STX_V2: u8 = 0xFD;
/// Header bytes (start byte included) of a MAVLink 1 frame.
pub const V1_HEADER: usize = 6;
/// Header bytes (start byte included) of a MAVLink 2 frame.
pub const V2_HEADER: usize = 10;
/// Bytes of a MAVLink 2 signature.
pub const SIGNATURE_LEN: usize = 13;
/// MAVLink 2 incompatibility flag: the frame is signed.
pub const IFLAG_SIGNED: u8 = 0x01;

/// What the bytes at the start of a buffer say about the frame there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameLen {
    /// Not a frame start (no start byte, or unknown incompatibility flags).
    Invalid,
    /// Not enough bytes for the header yet.
    NeedMore,
    /// The whole frame, checksum and signature included, is this many bytes.
    Len(usize),
}

/// The length of the frame starting at `b[0]`.
pub fn frame_len(b: &[u8]) -> FrameLen {
    let (header, v2) = match b.first() {
        Some(&STX_V2) => (V2_HEADER, true),
        Some(&STX_V1) => (V1_HEADER, false),
        Some(_) => return FrameLen::Invalid,
        None => return FrameLen::NeedMore,
    };
    if b.len() < header {
        return FrameLen::NeedMore;
    }
    let mut total = header + usize::from(b[1]) + 2;
    if v2 {
        if b[2] & !IFLAG_SIGNED != 0 {
            return FrameLen::Invalid;
        }
        if b[2] & IFLAG_SIGNED != 0 {
            total += SIGNATURE_LEN;
        }
    }
    FrameLen::Len(total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths() {
        assert_eq!(
            frame_len(&[STX_V1, 9, 0, 0, 0, 0]),
            FrameLen::Len(6 + 9 + 2)
        );
        assert_eq!(
            frame_len(&[STX_V2, 9, 0, 0, 0, 0, 0, 0, 0, 0]),
            FrameLen::Len(21)
        );
        assert_eq!(
            frame_len(&[STX_V2, 9, 1, 0, 0, 0, 0, 0, 0, 0]),
            FrameLen::Len(34)
        );
        assert_eq!(
            frame_len(&[STX_V2, 9, 2, 0, 0, 0, 0, 0, 0, 0]),
            FrameLen::Invalid
        );
        assert_eq!(frame_len(&[STX_V2, 9]), FrameLen::NeedMore);
        assert_eq!(frame_len(&[0x00]), FrameLen::Invalid);
        assert_eq!(frame_len(&[]), FrameLen::NeedMore);
    }
}
