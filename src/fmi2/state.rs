//! FMU states: in-memory snapshots and their portable byte format.
//!
//! Serialized layout (all integers little-endian):
//!
//! ```text
//! offset  size  field
//! 0       8     magic "WSFMUST\0"
//! 8       4     format version (FORMAT_VERSION)
//! 12      2     GUID length n
//! 14      n     GUID of the model (UTF-8)
//! 14+n    4     payload length m
//! 18+n    m     payload: postcard encoding of the snapshot (floats as IEEE-754 bits)
//! 18+n+m  4     CRC-32 (IEEE) of every byte before it
//! ```
//!
//! The payload does not depend on the process, the build or the platform's endianness;
//! truncated, corrupted or foreign bytes (another model, another version) are rejected with
//! a message that says which check failed.

use serde::{de::DeserializeOwned, Serialize};

/// Magic bytes at the start of a serialized state.
pub const MAGIC: &[u8; 8] = b"WSFMUST\0";
/// Version of the byte format; bump on any change of a snapshot's layout. Version 2: the
/// plant carries its next sensor sample (the pending time event of Model Exchange).
pub const FORMAT_VERSION: u32 = 2;

/// Encodes `snapshot` of the model with `guid`.
pub fn serialize<T: Serialize>(guid: &str, snapshot: &T) -> Result<Vec<u8>, String> {
    let payload = postcard::to_stdvec(snapshot).map_err(|e| format!("cannot encode the FMU state: {e}"))?;
    let mut out = Vec::with_capacity(payload.len() + guid.len() + 22);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(guid.len() as u16).to_le_bytes());
    out.extend_from_slice(guid.as_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

fn take<'a>(bytes: &'a [u8], at: &mut usize, n: usize, what: &str) -> Result<&'a [u8], String> {
    let end = at.checked_add(n).filter(|&e| e <= bytes.len()).ok_or_else(|| {
        format!("serialized FMU state is truncated: {} bytes, too short for its {what}", bytes.len())
    })?;
    let s = &bytes[*at..end];
    *at = end;
    Ok(s)
}

/// Decodes a state serialized for the model with `guid`.
pub fn deserialize<T: DeserializeOwned>(guid: &str, bytes: &[u8]) -> Result<T, String> {
    let mut at = 0;
    if take(bytes, &mut at, 8, "magic")? != MAGIC {
        return Err("bytes are not a serialized FMU state of this exporter (wrong magic)".into());
    }
    let version = u32::from_le_bytes(take(bytes, &mut at, 4, "version")?.try_into().unwrap_or_default());
    if version != FORMAT_VERSION {
        return Err(format!("serialized FMU state has format version {version}; expected {FORMAT_VERSION}"));
    }
    // The checksum first: a corrupted byte anywhere is reported as such.
    if bytes.len() < 4 + at {
        return Err(format!("serialized FMU state is truncated: {} bytes", bytes.len()));
    }
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let crc = u32::from_le_bytes(tail.try_into().unwrap_or_default());
    if crc32fast::hash(body) != crc {
        return Err(format!(
            "serialized FMU state is corrupted or truncated (checksum mismatch over {} bytes)",
            bytes.len()
        ));
    }
    let n = u16::from_le_bytes(take(body, &mut at, 2, "GUID length")?.try_into().unwrap_or_default());
    let g = take(body, &mut at, n as usize, "GUID")?;
    let m = u32::from_le_bytes(take(body, &mut at, 4, "payload length")?.try_into().unwrap_or_default());
    let payload = take(body, &mut at, m as usize, "payload")?;
    if at != body.len() {
        return Err(format!("serialized FMU state has {} bytes after its payload", body.len() - at));
    }
    if g != guid.as_bytes() {
        return Err(format!(
            "serialized FMU state belongs to the model with GUID {}; this instance is {guid}",
            String::from_utf8_lossy(g)
        ));
    }
    postcard::from_bytes(payload).map_err(|e| format!("serialized FMU state payload cannot be decoded: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_rejections() {
        let v = (1.5f64, -0.0f64, f64::MIN_POSITIVE, vec![1u32, 2, 3]);
        let b = serialize("{g}", &v).unwrap();
        let back: (f64, f64, f64, Vec<u32>) = deserialize("{g}", &b).unwrap();
        assert_eq!(back.0.to_bits(), v.0.to_bits());
        assert_eq!(back.1.to_bits(), v.1.to_bits());
        assert_eq!(back.3, v.3);
        for cut in 0..b.len() {
            let r: Result<(f64, f64, f64, Vec<u32>), _> = deserialize("{g}", &b[..cut]);
            assert!(r.is_err(), "truncated at {cut}");
        }
        let mut c = b.clone();
        c[20] ^= 1;
        let e = deserialize::<(f64, f64, f64, Vec<u32>)>("{g}", &c).unwrap_err();
        assert!(e.contains("checksum"), "{e}");
        let e = deserialize::<(f64, f64, f64, Vec<u32>)>("{h}", &b).unwrap_err();
        assert!(e.contains("belongs to"), "{e}");
        let mut d = b.clone();
        d[8] = 9;
        assert!(deserialize::<(f64, f64, f64, Vec<u32>)>("{g}", &d).unwrap_err().contains("version 9"));
    }
}
