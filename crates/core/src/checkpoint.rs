//! One checkpoint container for every engine (MD, DEM): a header that says what the payload is,
//! the hash of the config the run was made with, and a checksum of the payload, so that a
//! resumed run can refuse a checkpoint of another config and a damaged file is never read as a
//! state. The payload (the engine's state, bit for bit) is the engine's own format.
//!
//! Layout, little-endian:
//!
//! | bytes | what |
//! |---|---|
//! | 16 | magic `SINTERSCALE-CKPT` |
//! | 4 | container version (1) |
//! | 8 + n | kind: length, then UTF-8 (`md`, `dem`, …) |
//! | 4 | the payload format's version (the engine's) |
//! | 32 | config hash: SHA-256 of the config the run was made with (zeros: none given) |
//! | 8 | payload length |
//! | 32 | SHA-256 of the payload |
//! | n | payload |

use crate::error::InputError;
use serde::Serialize;
use sha2::{Digest, Sha256};
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 16] = b"SINTERSCALE-CKPT";
const VERSION: u32 = 1;

/// SHA-256 of the config a run was made with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ConfigHash(pub [u8; 32]);

impl ConfigHash {
    /// No config given (in-memory copies, tests).
    pub const NONE: ConfigHash = ConfigHash([0; 32]);

    pub fn of_bytes(b: &[u8]) -> Self {
        ConfigHash(Sha256::digest(b).into())
    }

    /// The hash of a config file's content (NONE if it cannot be read: the run then carries none).
    pub fn of_file(path: &Path) -> Self {
        std::fs::read(path).map(|b| Self::of_bytes(&b)).unwrap_or(Self::NONE)
    }

    /// The hash of a value's JSON text (serde_json writes struct fields in declaration order and
    /// maps sorted, so the text is canonical for a given type).
    pub fn of_value<T: Serialize + ?Sized>(v: &T) -> Self {
        Self::of_bytes(serde_json::to_string(v).expect("config values serialise").as_bytes())
    }

    pub fn is_none(&self) -> bool {
        *self == Self::NONE
    }

    pub fn to_hex(&self) -> String {
        self.0.iter().map(|x| format!("{x:02x}")).collect()
    }
}

/// A checkpoint: what it holds, the config it was made with, and the engine's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    pub kind: String,
    pub payload_version: u32,
    pub config_hash: ConfigHash,
    pub payload: Vec<u8>,
}

impl Checkpoint {
    pub fn new(kind: &str, payload_version: u32, config_hash: ConfigHash, payload: Vec<u8>) -> Self {
        Checkpoint { kind: kind.to_string(), payload_version, config_hash, payload }
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = self.header();
        b.extend_from_slice(&self.payload);
        b
    }

    /// The container's bytes before the payload (magic, versions, kind, config hash, payload
    /// length and checksum).
    fn header(&self) -> Vec<u8> {
        header(&self.kind, self.payload_version, self.config_hash, self.payload.len() as u64, Sha256::digest(&self.payload).into())
    }

    /// Parses a container holding a payload of `kind`; refuses another kind, a truncated file and
    /// a payload whose checksum does not match.
    pub fn from_bytes(b: &[u8], kind: &str) -> Result<Checkpoint, String> {
        let mut at = 0usize;
        let mut take = |n: usize| -> Result<&[u8], String> {
            let s = b.get(at..at.checked_add(n).ok_or("truncated")?).ok_or("truncated")?;
            at += n;
            Ok(s)
        };
        if take(16)? != MAGIC {
            return Err("not a sinterscale checkpoint (wrong magic)".into());
        }
        let version = u32::from_le_bytes(take(4)?.try_into().unwrap());
        if version != VERSION {
            return Err(format!("checkpoint container version {version}; this build reads {VERSION}"));
        }
        let n = u64::from_le_bytes(take(8)?.try_into().unwrap());
        if n > 64 {
            return Err("corrupt header (kind)".into());
        }
        let k = String::from_utf8(take(n as usize)?.to_vec()).map_err(|_| "corrupt header (kind)")?;
        if k != kind {
            return Err(format!("a `{k}` checkpoint, expected a `{kind}` one"));
        }
        let payload_version = u32::from_le_bytes(take(4)?.try_into().unwrap());
        let config_hash = ConfigHash(take(32)?.try_into().unwrap());
        let len = u64::from_le_bytes(take(8)?.try_into().unwrap());
        let sum: [u8; 32] = take(32)?.try_into().unwrap();
        let len = usize::try_from(len).map_err(|_| "truncated")?;
        let payload = take(len)?.to_vec();
        if at != b.len() {
            return Err(format!("{} bytes after the payload", b.len() - at));
        }
        if <[u8; 32]>::from(Sha256::digest(&payload)) != sum {
            return Err("the payload's checksum does not match (the file is damaged)".into());
        }
        Ok(Checkpoint { kind: k, payload_version, config_hash, payload })
    }

    /// Writes the checkpoint atomically.
    ///
    /// Test hook for the kill-and-resume tests: with `SINTERSCALE_TEST_ABORT_AFTER_CHECKPOINTS=N`
    /// in the environment the process aborts (stops at once, as a SIGKILL would) right after its
    /// N-th checkpoint, so that a test can interrupt a run at a known point and resume it.
    pub fn write(&self, path: &Path) -> Result<(), InputError> {
        // the header, then the payload from where it is: no second copy of it
        write_streamed(path, &self.kind, self.payload_version, self.config_hash, &|out| out.write_all(&self.payload))
    }

    /// Reads a checkpoint of `kind`; errors name the file.
    pub fn read(path: &Path, kind: &str) -> Result<Checkpoint, InputError> {
        let b = std::fs::read(path).map_err(|source| InputError::Read { path: path.to_path_buf(), source })?;
        Self::from_bytes(&b, kind).map_err(|message| InputError::File { file: path.to_path_buf(), message })
    }

    /// Refuses a checkpoint made with another config than `expected` (when both carry one).
    pub fn check_config(&self, expected: &ConfigHash) -> Result<(), String> {
        if self.config_hash.is_none() || expected.is_none() || self.config_hash == *expected {
            Ok(())
        } else {
            Err(format!(
                "the checkpoint was made with another config (hash {}…, this config {}…)",
                &self.config_hash.to_hex()[..12],
                &expected.to_hex()[..12]
            ))
        }
    }
}

fn header(kind: &str, payload_version: u32, config_hash: ConfigHash, len: u64, digest: [u8; 32]) -> Vec<u8> {
    let mut b = Vec::with_capacity(128 + kind.len());
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&VERSION.to_le_bytes());
    b.extend_from_slice(&(kind.len() as u64).to_le_bytes());
    b.extend_from_slice(kind.as_bytes());
    b.extend_from_slice(&payload_version.to_le_bytes());
    b.extend_from_slice(&config_hash.0);
    b.extend_from_slice(&len.to_le_bytes());
    b.extend_from_slice(&digest);
    b
}

/// A sink that only counts and hashes what is written to it.
#[derive(Default)]
struct Digesting {
    hasher: Sha256,
    len: u64,
}

impl Write for Digesting {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.hasher.update(buf);
        self.len += buf.len() as u64;
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Writes a checkpoint container atomically with a payload that `payload` writes, without
/// holding the payload in memory (a DEM world of a million spheres is ~700 MB of payload): it is
/// written twice, first to a digest (its length and checksum, which the header holds), then to
/// the file. `payload` must write the same bytes both times. The file is [`Checkpoint::write`]'s.
pub fn write_streamed(
    path: &Path,
    kind: &str,
    payload_version: u32,
    config_hash: ConfigHash,
    payload: &dyn Fn(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), InputError> {
    let fail = |e: std::io::Error| InputError::Write { path: path.to_path_buf(), source: e };
    let mut d = Digesting::default();
    payload(&mut d).map_err(fail)?;
    let mut f = crate::io::AtomicFile::create(path)?;
    f.write_all(&header(kind, payload_version, config_hash, d.len, d.hasher.finalize().into())).map_err(fail)?;
    let mut counted = Counting { inner: &mut f, len: 0 };
    payload(&mut counted).map_err(fail)?;
    if counted.len != d.len {
        return Err(fail(std::io::Error::other("the checkpoint's payload changed between its two passes")));
    }
    f.commit()?;
    abort_after_checkpoints();
    Ok(())
}

struct Counting<'a, T: Write> {
    inner: &'a mut T,
    len: u64,
}

impl<T: Write> Write for Counting<'_, T> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.len += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// The test hook `SINTERSCALE_TEST_ABORT_AFTER_CHECKPOINTS=N`: the process aborts after its N-th
/// checkpoint (an interrupted run, for the resume tests).
fn abort_after_checkpoints() {
    static WRITTEN: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let k = WRITTEN.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
    if let Some(n) = std::env::var("SINTERSCALE_TEST_ABORT_AFTER_CHECKPOINTS").ok().and_then(|v| v.parse::<u64>().ok()) {
        if k >= n {
            std::process::abort();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_every_damage_refused() {
        let h = ConfigHash::of_bytes(b"steps = 10\n");
        let c = Checkpoint::new("dem", 2, h, (0..200u8).collect());
        let b = c.to_bytes();
        assert_eq!(Checkpoint::from_bytes(&b, "dem").unwrap(), c);
        assert!(Checkpoint::from_bytes(&b, "md").unwrap_err().contains("`dem` checkpoint"));
        // a flipped byte anywhere in the payload is caught by the checksum
        let mut bad = b.clone();
        let k = bad.len() - 17;
        bad[k] ^= 1;
        assert!(Checkpoint::from_bytes(&bad, "dem").unwrap_err().contains("checksum"));
        assert!(Checkpoint::from_bytes(&b[..b.len() - 1], "dem").unwrap_err().contains("truncated"));
        let mut long = b.clone();
        long.push(0);
        assert!(Checkpoint::from_bytes(&long, "dem").is_err());
        assert!(Checkpoint::from_bytes(b"SINTERSCALE-DEM2", "dem").unwrap_err().contains("magic"));
        // the config hash travels; another config is refused, none given is accepted
        assert!(c.check_config(&h).is_ok() && c.check_config(&ConfigHash::NONE).is_ok());
        assert!(c.check_config(&ConfigHash::of_bytes(b"steps = 11\n")).unwrap_err().contains("another config"));
        assert_eq!(ConfigHash::of_value(&[1, 2]), ConfigHash::of_bytes(b"[1,2]"));
    }

    /// A streamed checkpoint is the container of the payload assembled whole in memory, and a
    /// payload that does not write the same bytes twice is refused, leaving no file.
    #[test]
    fn a_streamed_checkpoint_is_the_whole_ones_file() {
        let d = tempfile::tempdir().unwrap();
        let h = ConfigHash::of_bytes(b"steps = 10\n");
        let payload: Vec<u8> = (0..100_000u32).map(|k| (k * 7 % 251) as u8).collect();
        write_streamed(&d.path().join("streamed.bin"), "dem", 2, h, &|out| {
            for c in payload.chunks(333) {
                out.write_all(c)?;
            }
            Ok(())
        })
        .unwrap();
        let whole = Checkpoint::new("dem", 2, h, payload.clone()).to_bytes();
        assert!(std::fs::read(d.path().join("streamed.bin")).unwrap() == whole, "the same bytes");
        assert_eq!(Checkpoint::read(&d.path().join("streamed.bin"), "dem").unwrap().payload, payload);
        let calls = std::cell::Cell::new(0);
        let e = write_streamed(&d.path().join("changing.bin"), "dem", 2, h, &|out| {
            calls.set(calls.get() + 1);
            out.write_all(&payload[..1000 * calls.get()])
        })
        .unwrap_err();
        assert!(e.to_string().contains("changed between its two passes"), "{e}");
        assert!(!d.path().join("changing.bin").exists());
    }
}
