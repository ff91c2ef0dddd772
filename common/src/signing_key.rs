//! The MAVLink 2 signing key, loaded the one way both sides accept it: from a key file that only
//! its owner can read, holding exactly 32 raw bytes or 64 hex digits (one trailing newline
//! allowed), or from an environment variable holding 64 hex digits. Never from a config file,
//! never printed: [`SigningKey`]'s `Debug` shows no byte of it and no error message quotes it.
//!
//! This is only the key: signing and verifying frames is each side's framing code (on top of the
//! `mavlink` crate's `SigningData`).

use std::fmt;
use std::path::{Path, PathBuf};

/// The environment variable the companion (`wingman run`) reads the key from when its
/// `[link.signing]` has no `key_file`.
pub const COMPANION_KEY_ENV: &str = "WINGMAN_SIGNING_KEY";
/// The environment variable the fake autopilot fleet (`wingman-sitl`) reads the key from when
/// its `[signing]` has no `key_file`.
pub const SITL_KEY_ENV: &str = "WINGMAN_SITL_SIGNING_KEY";

/// A 32-byte MAVLink 2 secret key. `Debug` is redacted; compare with `==`.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SigningKey(<redacted>)")
    }
}

/// Why a key could not be loaded. The messages name the file or variable, never the key.
#[derive(Debug)]
pub enum KeyError {
    /// The key file cannot be read.
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// The key file is readable (or writable) by its group or by others.
    Permissions { path: PathBuf, mode: u32 },
    /// The contents are not 32 raw bytes or 64 hex digits.
    Format { source: String, len: usize },
    /// No key file given and the environment variable is not set.
    Missing { env: String },
}

impl fmt::Display for KeyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KeyError::Io { path, error } => {
                write!(f, "cannot read signing key file {}: {error}", path.display())
            }
            KeyError::Permissions { path, mode } => write!(
                f,
                "signing key file {} has mode {mode:03o}: it must not be accessible by group or others (chmod 600 {})",
                path.display(),
                path.display()
            ),
            KeyError::Format { source, len } => write!(
                f,
                "signing key in {source} is {len} bytes: must be exactly 32 raw bytes or 64 hex digits (one trailing newline allowed)"
            ),
            KeyError::Missing { env } => write!(
                f,
                "signing is on but no key is given: set key_file (a file only you can read) or the {env} environment variable (64 hex digits)"
            ),
        }
    }
}

impl std::error::Error for KeyError {}

fn hex_digit(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

fn parse_hex(h: &[u8]) -> Option<[u8; 32]> {
    if h.len() != 64 {
        return None;
    }
    let mut key = [0u8; 32];
    for (k, pair) in key.iter_mut().zip(h.chunks_exact(2)) {
        *k = hex_digit(pair[0])? << 4 | hex_digit(pair[1])?;
    }
    Some(key)
}

fn strip_newline(b: &[u8]) -> &[u8] {
    let b = b.strip_suffix(b"\n").unwrap_or(b);
    b.strip_suffix(b"\r").unwrap_or(b)
}

impl SigningKey {
    /// A key from its bytes (for tests and callers that hold the key already).
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    /// The key's bytes, to hand to the signing code. Do not log them.
    pub fn expose(&self) -> &[u8; 32] {
        &self.0
    }

    /// Key material as found in a file or variable named `source`: 32 raw bytes, or 64 hex
    /// digits with at most one trailing newline.
    pub fn parse(bytes: &[u8], source: &str) -> Result<Self, KeyError> {
        if let Ok(raw) = <[u8; 32]>::try_from(bytes) {
            // 32 bytes of hex would be a 128-bit key typed short, not a raw key: refuse it.
            if !raw.iter().all(|b| hex_digit(*b).is_some()) {
                return Ok(Self(raw));
            }
        }
        parse_hex(strip_newline(bytes))
            .map(Self)
            .ok_or_else(|| KeyError::Format {
                source: source.to_string(),
                len: bytes.len(),
            })
    }

    /// The key in `path`, refused if the file is accessible by group or others (Unix).
    pub fn from_file(path: &Path) -> Result<Self, KeyError> {
        let io = |error| KeyError::Io {
            path: path.to_path_buf(),
            error,
        };
        let meta = std::fs::metadata(path).map_err(io)?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(KeyError::Permissions {
                    path: path.to_path_buf(),
                    mode,
                });
            }
        }
        if !meta.is_file() {
            return Err(io(std::io::Error::other("not a regular file")));
        }
        let bytes = std::fs::read(path).map_err(io)?;
        Self::parse(&bytes, &format!("file {}", path.display()))
    }

    /// The key in environment variable `var` (64 hex digits), `None` if it is not set.
    pub fn from_env(var: &str) -> Result<Option<Self>, KeyError> {
        match std::env::var_os(var) {
            None => Ok(None),
            Some(v) => {
                let b = v.as_encoded_bytes();
                parse_hex(strip_newline(b))
                    .map(|k| Some(Self(k)))
                    .ok_or_else(|| KeyError::Format {
                        source: format!("environment variable {var}"),
                        len: b.len(),
                    })
            }
        }
    }

    /// The key from `key_file` if given, else from `env`; an error if neither has one.
    pub fn load(key_file: Option<&Path>, env: &str) -> Result<Self, KeyError> {
        match key_file {
            Some(p) => Self::from_file(p),
            None => Self::from_env(env)?.ok_or_else(|| KeyError::Missing {
                env: env.to_string(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_file(name: &str, contents: &[u8], mode: u32) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("wingman-key-{}-{name}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let p = dir.join("key");
        std::fs::write(&p, contents).expect("write");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).expect("chmod");
        }
        p
    }

    #[test]
    fn hex_and_raw_forms() {
        let hex = "0123456789abcdefABCDEF0123456789".repeat(2);
        let k = SigningKey::parse(hex.as_bytes(), "t").expect("hex");
        assert_eq!(k.expose()[0], 0x01);
        assert_eq!(k.expose()[8], 0xab);
        let nl = format!("{hex}\n");
        assert_eq!(SigningKey::parse(nl.as_bytes(), "t").ok(), Some(k.clone()));
        let crlf = format!("{hex}\r\n");
        assert_eq!(SigningKey::parse(crlf.as_bytes(), "t").ok(), Some(k));
        let raw = [0xF0u8; 32];
        assert_eq!(
            SigningKey::parse(&raw, "t").ok(),
            Some(SigningKey::from_bytes(raw))
        );
        for bad in [
            &b""[..],
            b"abc",
            &[0u8; 31],
            &[0u8; 33],
            &hex.as_bytes()[..63],
            format!("{hex}\n\n").as_bytes(),
            format!("{hex}0").as_bytes(),
            "g".repeat(64).as_bytes(),
            "a".repeat(32).as_bytes(),
        ] {
            let e = SigningKey::parse(bad, "file k").expect_err("bad");
            assert!(e.to_string().contains("file k"), "{e}");
        }
    }

    #[test]
    fn debug_and_errors_show_no_key() {
        let hex = "5a".repeat(32);
        let k = SigningKey::parse(hex.as_bytes(), "t").expect("hex");
        assert_eq!(format!("{k:?}"), "SigningKey(<redacted>)");
        let bad = format!("{hex}zz");
        let e = SigningKey::parse(bad.as_bytes(), "t").expect_err("bad");
        assert!(!e.to_string().contains("5a5a"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn key_file_permissions() {
        let hex = format!("{}\n", "11".repeat(32));
        let ok = temp_file("ok", hex.as_bytes(), 0o600);
        assert_eq!(
            SigningKey::from_file(&ok).ok(),
            Some(SigningKey::from_bytes([0x11; 32]))
        );
        for mode in [0o640, 0o604, 0o660, 0o644] {
            let p = temp_file(&format!("m{mode:o}"), hex.as_bytes(), mode);
            let e = SigningKey::from_file(&p).expect_err("mode");
            assert!(
                matches!(e, KeyError::Permissions { .. }) && e.to_string().contains("chmod 600"),
                "{e}"
            );
        }
        let missing = SigningKey::from_file(Path::new("/nonexistent/wingman/key"))
            .expect_err("missing")
            .to_string();
        assert!(missing.contains("/nonexistent/wingman/key"), "{missing}");
    }

    #[test]
    fn missing_everything_names_the_variable() {
        let e = SigningKey::load(None, "WINGMAN_TEST_UNSET_VARIABLE_8").expect_err("none");
        assert!(
            e.to_string().contains("WINGMAN_TEST_UNSET_VARIABLE_8"),
            "{e}"
        );
    }
}
