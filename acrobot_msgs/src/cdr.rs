//! CDR (OMG CDR v1, "XCDR1", as ROS 2 uses it) encoding with the 4-byte encapsulation header.
//!
//! A serialized ROS 2 message is `[0x00, id, opt_hi, opt_lo] ++ body`, where `id` is `0x01`
//! (CDR_LE, what every ROS 2 middleware sends on little-endian hosts) or `0x00` (CDR_BE), and the
//! body is the fields in `.msg` order, each primitive aligned to its own size `s ∈ {1, 2, 4, 8}`
//! relative to the start of the body: `offset ← ⌈offset / s⌉·s`. A `string` is a `uint32` length
//! `n + 1`, the `n` UTF-8 bytes and a NUL; a `T[]` is a `uint32` element count followed by the
//! elements; nested messages are inlined with no extra alignment.
//!
//! The body is produced and parsed by the `cdr-encoding` crate — the serializer rustdds (and so
//! ros2-client) uses on the wire — so `to_cdr` is byte-identical to what our DDS nodes publish.
//! The recorder and the bag reader use these helpers without any DDS.

use serde::{de::DeserializeOwned, Serialize};

/// The encapsulation identifier of little-endian plain CDR.
pub const CDR_LE: [u8; 2] = [0x00, 0x01];
/// The encapsulation identifier of big-endian plain CDR.
pub const CDR_BE: [u8; 2] = [0x00, 0x00];
/// Length of the encapsulation header.
pub const HEADER_LEN: usize = 4;

/// Why bytes could not be encoded or decoded.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CdrError {
    #[error("CDR payload of {len} bytes is shorter than the 4-byte encapsulation header")]
    TooShort { len: usize },
    #[error("unsupported encapsulation identifier {0:02x?} (only CDR_LE 00 01 and CDR_BE 00 00)")]
    UnsupportedEncapsulation([u8; 2]),
    #[error("CDR decode failed in the body ({body_len} bytes): {message}")]
    Decode { body_len: usize, message: String },
    #[error("CDR body has {extra} bytes after the message (more than the ≤ 3 bytes of alignment padding)")]
    TrailingBytes { extra: usize },
    #[error("CDR encode failed: {0}")]
    Encode(String),
}

/// Serialize `msg` as CDR_LE with the encapsulation header `00 01 00 00`.
///
/// Fails only for values CDR cannot represent (e.g. a sequence longer than `u32::MAX`).
pub fn to_cdr<T: Serialize>(msg: &T) -> Result<Vec<u8>, CdrError> {
    let mut out = Vec::with_capacity(64);
    to_cdr_into(msg, &mut out)?;
    Ok(out)
}

/// Like [`to_cdr`], appending to `out` (reuses the caller's buffer).
pub fn to_cdr_into<T: Serialize>(msg: &T, out: &mut Vec<u8>) -> Result<(), CdrError> {
    let start = out.len();
    out.extend_from_slice(&[CDR_LE[0], CDR_LE[1], 0, 0]);
    if let Err(e) = cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut *out, msg) {
        out.truncate(start);
        return Err(CdrError::Encode(e.to_string()));
    }
    Ok(())
}

/// Decode a CDR payload (with its encapsulation header, CDR_LE or CDR_BE).
///
/// Up to 3 trailing bytes after the message are accepted (the alignment padding some writers,
/// e.g. Cyclone DDS, add and announce in the options field); more is an error. Never panics.
pub fn from_cdr<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    if bytes.len() < HEADER_LEN {
        return Err(CdrError::TooShort { len: bytes.len() });
    }
    let id = [bytes[0], bytes[1]];
    let body = &bytes[HEADER_LEN..];
    let decoded = match id {
        CDR_LE => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        CDR_BE => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        other => return Err(CdrError::UnsupportedEncapsulation(other)),
    };
    let (value, used) = decoded.map_err(|e| CdrError::Decode { body_len: body.len(), message: e.to_string() })?;
    let extra = body.len().saturating_sub(used);
    if extra > 3 {
        return Err(CdrError::TrailingBytes { extra });
    }
    Ok(value)
}
