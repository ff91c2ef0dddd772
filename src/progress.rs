//! The one progress line on stderr while a command waits or flies ("waiting for telemetry: 3 of 5
//! vehicles", "horizon 4 of 8 flown: reached"): rewritten in place on a terminal, and not printed
//! at all when stderr is not one (logs and the table are the record there). Display only.

use std::io::{IsTerminal, Write};

/// What a run reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// Waiting for the fleet's first telemetry.
    Waiting { heard: usize, of: usize },
    /// Horizon `k` (0-based) of `max` closed, with the verdict so far.
    Flown {
        k: usize,
        max: usize,
        verdict: &'static str,
    },
}

impl std::fmt::Display for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Progress::Waiting { heard, of } => {
                write!(f, "waiting for telemetry: {heard} of {of} vehicles heard")
            }
            Progress::Flown { k, max, verdict } => {
                write!(f, "horizon {} of {max} flown: {verdict}", k + 1)
            }
        }
    }
}

/// Called with every progress report.
pub type ProgressCallback = Box<dyn FnMut(&Progress) + Send>;

/// Writes the progress line to stderr, in place, if stderr is a terminal.
pub struct ProgressLine {
    tty: bool,
    last: String,
}

impl Default for ProgressLine {
    fn default() -> Self {
        Self {
            tty: std::io::stderr().is_terminal(),
            last: String::new(),
        }
    }
}

impl ProgressLine {
    /// Show `p` (unchanged text is not rewritten).
    pub fn show(&mut self, p: &Progress) {
        let text = p.to_string();
        if !self.tty || text == self.last {
            return;
        }
        let mut e = std::io::stderr().lock();
        let _ = write!(e, "\r\x1b[2K{text}");
        let _ = e.flush();
        self.last = text;
    }

    /// Clear the line (before other output and at the end).
    pub fn clear(&mut self) {
        if self.tty && !self.last.is_empty() {
            let mut e = std::io::stderr().lock();
            let _ = write!(e, "\r\x1b[2K");
            let _ = e.flush();
            self.last.clear();
        }
    }
}
