//! The `.tlog` recorder: every frame sent and every frame received and accepted on every link,
//! each preceded by its Unix-epoch time in microseconds as an 8-byte big-endian integer (the
//! format MAVProxy and QGroundControl write and pymavlink, `mavlogdump` and MAVExplorer read).
//!
//! Frames that were received but refused (by signing, or by the link protocol: implausible
//! telemetry, an unknown system id) never go there as if received: they go, in the same format,
//! to a separate rejects file next to it (`flight.tlog` -> `flight.rejects.tlog`), so the tlog
//! says what the companion believed and the rejects file what it was sent besides. Bytes that
//! are no frame at all (bad CRC, garbage) are counted by the link, not recorded.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use super::error::LinkError;

/// A shared, append-only tlog writer and its rejects file.
#[derive(Debug)]
pub struct Tlog {
    out: Mutex<BufWriter<File>>,
    rejects: Mutex<BufWriter<File>>,
    rejects_path: PathBuf,
    failed: AtomicBool,
}

/// The rejects file of a tlog: `flight.tlog` -> `flight.rejects.tlog`.
pub fn rejects_path(tlog: &Path) -> PathBuf {
    tlog.with_extension("rejects.tlog")
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    match m.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

fn now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

impl Tlog {
    /// Create (truncate) the file and its rejects file.
    pub fn create(path: &Path) -> Result<Self, LinkError> {
        let create = |p: &Path| {
            File::create(p).map_err(|e| LinkError::Io {
                what: format!("cannot create tlog {}", p.display()),
                source: e,
            })
        };
        let rejects_path = rejects_path(path);
        Ok(Self {
            out: Mutex::new(BufWriter::new(create(path)?)),
            rejects: Mutex::new(BufWriter::new(create(&rejects_path)?)),
            rejects_path,
            failed: AtomicBool::new(false),
        })
    }

    /// Where refused frames go.
    pub fn rejects_path(&self) -> &Path {
        &self.rejects_path
    }

    /// Append one frame (sent, or received and accepted) stamped with the current time.
    pub fn record(&self, frame: &[u8]) {
        self.record_at(now_us(), frame);
    }

    /// Append one received frame that was refused to the rejects file, never to the tlog.
    pub fn record_reject(&self, frame: &[u8]) {
        self.write(&self.rejects, now_us(), frame);
    }

    /// Append one frame with an explicit timestamp (µs since the Unix epoch).
    pub fn record_at(&self, unix_us: u64, frame: &[u8]) {
        self.write(&self.out, unix_us, frame);
    }

    fn write(&self, to: &Mutex<BufWriter<File>>, unix_us: u64, frame: &[u8]) {
        let mut out = lock(to);
        let r = out
            .write_all(&unix_us.to_be_bytes())
            .and_then(|_| out.write_all(frame));
        if let Err(e) = r {
            if !self.failed.swap(true, Ordering::Relaxed) {
                tracing::warn!(error = %e, "tlog write failed; further frames may be missing");
            }
        }
    }

    /// Flush buffered frames to the files.
    pub fn flush(&self) -> Result<(), LinkError> {
        for w in [&self.out, &self.rejects] {
            lock(w).flush().map_err(|e| LinkError::Io {
                what: "cannot flush tlog".into(),
                source: e,
            })?;
        }
        Ok(())
    }
}

impl Drop for Tlog {
    fn drop(&mut self) {
        let _ = self.flush();
    }
}
