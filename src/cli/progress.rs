//! A one-line progress bar on stderr, drawn only when stderr is a terminal (so logs and CI stay clean).

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::Instant;

pub struct Progress {
    enabled: bool,
    started: Instant,
    last: Mutex<(usize, Instant)>,
    label: &'static str,
}

impl Progress {
    pub fn new(label: &'static str) -> Progress {
        Progress {
            enabled: std::io::stderr().is_terminal(),
            started: Instant::now(),
            last: Mutex::new((0, Instant::now())),
            label,
        }
    }

    /// Shows `done` of `total` with `note`; calls from several threads keep the largest `done`.
    pub fn update(&self, done: usize, total: usize, note: &str) {
        if !self.enabled {
            return;
        }
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        if done < last.0 || (last.1.elapsed().as_millis() < 100 && done != total) {
            return;
        }
        *last = (done, Instant::now());
        let width = 30;
        let filled = (done * width).checked_div(total).unwrap_or(0).min(width);
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r{} [{}{}] {done}/{total} {note} {:.1} s   ",
            self.label,
            "#".repeat(filled),
            " ".repeat(width - filled),
            self.started.elapsed().as_secs_f64()
        );
        let _ = err.flush();
    }

    pub fn finish(&self) {
        if self.enabled {
            eprintln!();
        }
    }
}
