//! The `.tlog` recorder: every frame sent and received on every link, each preceded by its
//! Unix-epoch time in microseconds as an 8-byte big-endian integer (the format MAVProxy and
//! QGroundControl write and pymavlink, `mavlogdump` and MAVExplorer read).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use super::error::LinkError;

/// A shared, append-only tlog writer.
#[derive(Debug)]
pub struct Tlog {
    out: Mutex<BufWriter<File>>,
    failed: AtomicBool,
}

impl Tlog {
    /// Create (truncate) the file.
    pub fn create(path: &Path) -> Result<Self, LinkError> {
        let f = File::create(path).map_err(|e| LinkError::Io {
            what: format!("cannot create tlog {}", path.display()),
            source: e,
        })?;
        Ok(Self {
            out: Mutex::new(BufWriter::new(f)),
            failed: AtomicBool::new(false),
        })
    }

    /// Append one frame stamped with the current time.
    pub fn record(&self, frame: &[u8]) {
        let us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        self.record_at(us, frame);
    }

    /// Append one frame with an explicit timestamp (µs since the Unix epoch).
    pub fn record_at(&self, unix_us: u64, frame: &[u8]) {
        let mut out = match self.out.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        let r = out
            .write_all(&unix_us.to_be_bytes())
            .and_then(|_| out.write_all(frame));
        if let Err(e) = r {
            if !self.failed.swap(true, Ordering::Relaxed) {
                tracing::warn!(error = %e, "tlog write failed; further frames may be missing");
            }
        }
    }

    /// Flush buffered frames to the file.
    pub fn flush(&self) -> Result<(), LinkError> {
        let mut out = match self.out.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        out.flush().map_err(|e| LinkError::Io {
            what: "cannot flush tlog".into(),
            source: e,
        })
    }
}

impl Drop for Tlog {
    fn drop(&mut self) {
        let _ = self.flush();
    }
}
