//! MAVLink 2 message signing of one vehicle, as an autopilot with a signing key does it: every
//! frame it sends is signed, and every frame it receives must carry a valid signature with a
//! timestamp newer than the last one of its stream (link id, system, component) and not more than
//! a minute older than the newest it has seen; anything else (unsigned, MAVLink 1, wrong key,
//! replayed, stale) is refused before it can act. The timestamp rules and the SHA-256 signature
//! are the `mavlink` crate's [`SigningData`]; the key comes from
//! [`wingman_common::signing_key`].
//!
//! Not the policy of what a refused frame does to the vehicle (nothing) or how it is counted and
//! reported: that is the vehicle task's.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, Message, SigningConfig, SigningData};
use wingman_common::mavframe::{IFLAG_SIGNED, SIGNATURE_LEN, STX_V2, V2_HEADER};
use wingman_common::SigningKey;

/// The signing state of one vehicle (one key, one link id, the timestamps of every stream).
pub struct VehicleSigning {
    key: [u8; 32],
    data: SigningData,
}

impl std::fmt::Debug for VehicleSigning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("VehicleSigning(<key redacted>)")
    }
}

/// Why a received frame was refused.
pub const UNSIGNED: &str = "unsigned frame";
/// A MAVLink 1 frame cannot be signed.
pub const UNSIGNED_V1: &str = "unsigned MAVLink 1 frame";
/// The signature does not match the key.
pub const BAD_SIGNATURE: &str = "bad signature (wrong key or altered frame)";
/// A valid signature with an old timestamp.
pub const REPLAYED: &str = "replayed or stale timestamp";

fn raw_of(frame: &[u8]) -> Option<MAVLinkV2MessageRaw> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.as_mut_slice()
        .get_mut(..frame.len())?
        .copy_from_slice(frame);
    Some(raw)
}

impl VehicleSigning {
    /// Sign with `key` and `link_id`; accept only frames signed with `key`.
    pub fn new(key: &SigningKey, link_id: u8) -> Self {
        let key = *key.expose();
        Self {
            key,
            data: SigningData::from_config(SigningConfig::new(key, link_id, true, false)),
        }
    }

    /// Checks one whole, CRC-valid frame (MAVLink 1 or 2, signature included).
    pub fn verify(&self, frame: &[u8]) -> Result<(), &'static str> {
        if frame.first() != Some(&STX_V2) {
            return Err(UNSIGNED_V1);
        }
        if frame.get(2).is_none_or(|f| f & IFLAG_SIGNED == 0) {
            return Err(UNSIGNED);
        }
        let raw = raw_of(frame).ok_or(BAD_SIGNATURE)?;
        let mut want = [0u8; 6];
        raw.calculate_signature(&self.key, &mut want);
        if want != raw.signature_value() {
            return Err(BAD_SIGNATURE);
        }
        if self.data.verify_signature(&raw) {
            Ok(())
        } else {
            Err(REPLAYED)
        }
    }

    /// Signs an unsigned MAVLink 2 frame (header, payload, CRC): sets the signed flag, fixes the
    /// CRC and appends link id, timestamp and signature. Anything else is returned unchanged.
    pub fn sign(&self, frame: &[u8]) -> Vec<u8> {
        let unsigned_v2 = frame.len() >= V2_HEADER + 2
            && frame[0] == STX_V2
            && frame[2] == 0
            && frame.len() == V2_HEADER + usize::from(frame[1]) + 2;
        if !unsigned_v2 {
            return frame.to_vec();
        }
        let mut f = frame.to_vec();
        f[2] = IFLAG_SIGNED;
        let msg_id = u32::from(f[7]) | (u32::from(f[8]) << 8) | (u32::from(f[9]) << 16);
        let crc_end = f.len() - 2;
        let crc = mavlink::calculate_crc(&f[1..crc_end], MavMessage::extra_crc(msg_id));
        f[crc_end..].copy_from_slice(&crc.to_le_bytes());
        f.extend_from_slice(&[0u8; SIGNATURE_LEN]);
        let Some(mut raw) = raw_of(&f) else {
            return frame.to_vec();
        };
        self.data.sign_message(&mut raw);
        raw.raw_bytes().to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::encode;
    use mavlink::dialects::common::HEARTBEAT_DATA;

    #[test]
    fn signed_frames_verify_once_and_only_with_the_key() {
        let key = SigningKey::from_bytes([3; 32]);
        let tx = VehicleSigning::new(&key, 0);
        let rx = VehicleSigning::new(&key, 0);
        let other = VehicleSigning::new(&SigningKey::from_bytes([4; 32]), 0);
        let plain = encode(1, 0, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let signed = tx.sign(&plain);
        assert_eq!(signed.len(), plain.len() + SIGNATURE_LEN);
        assert_eq!(other.verify(&signed), Err(BAD_SIGNATURE));
        assert_eq!(rx.verify(&signed), Ok(()));
        assert_eq!(rx.verify(&signed), Err(REPLAYED));
        assert_eq!(rx.verify(&plain), Err(UNSIGNED));
        let mut altered = tx.sign(&plain);
        altered[12] ^= 1;
        assert_eq!(rx.verify(&altered), Err(BAD_SIGNATURE));
        assert_eq!(rx.verify(&tx.sign(&plain)), Ok(()), "a newer one passes");
        assert_eq!(tx.sign(&signed), signed, "already signed: unchanged");
        assert!(!format!("{tx:?}").contains('3'));
    }
}
