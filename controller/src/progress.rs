//! The progress line of long commands (`controller bench`; `sim-bridge` runs, `sweep`, `stress`
//! and `soak`): an [`indicatif`] bar on stderr when stderr is a terminal, nothing at all when it
//! is not (CI logs, pipes, files), and a `tracing` writer ([`LogWriter`]) that prints log lines
//! above the bar instead of through it.
//!
//! One bar is shown at a time: a [`Progress`] made while another is shown stays hidden, so a
//! command that runs a scenario inside a longer one keeps the outer bar. The bar is redrawn at
//! most [`REFRESH_HZ`] times per second, whatever the update rate.

use std::io::Write;
use std::sync::{Mutex, PoisonError};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tracing_subscriber::fmt::MakeWriter;

/// Most redraws of the bar per second.
pub const REFRESH_HZ: u8 = 10;

/// The bar shown now, if any: the log writer prints above it.
static SHOWN: Mutex<Option<ProgressBar>> = Mutex::new(None);

fn shown() -> std::sync::MutexGuard<'static, Option<ProgressBar>> {
    SHOWN.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A progress bar on stderr, hidden unless stderr is a terminal; cleared when dropped.
pub struct Progress {
    line: ProgressLine,
    registered: bool,
}

/// A handle on a [`Progress`] bar that other threads can update (cheap to clone).
#[derive(Clone)]
pub struct ProgressLine {
    bar: ProgressBar,
}

impl Progress {
    /// A bar of `total` units named `label`, the count done shown as `done/total`; shown only
    /// when stderr is a terminal and no other bar is shown.
    pub fn new(total: u64, label: &str) -> Progress {
        Progress::styled(
            total,
            label,
            "{prefix} {pos}/{len} {msg} [{wide_bar}] {elapsed}",
        )
    }

    /// A bar like [`Progress::new`] without the count: the message says how far it is.
    pub fn without_count(total: u64, label: &str) -> Progress {
        Progress::styled(total, label, "{prefix} {msg} [{wide_bar}] {elapsed}")
    }

    fn styled(total: u64, label: &str, template: &str) -> Progress {
        let mut slot = shown();
        let target = ProgressDrawTarget::stderr_with_hz(REFRESH_HZ);
        if slot.is_some() || target.is_hidden() {
            return Progress::hidden(total);
        }
        let bar = ProgressBar::with_draw_target(Some(total), target);
        bar.set_style(
            ProgressStyle::with_template(template)
                .expect("a valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        *slot = Some(bar.clone());
        Progress {
            line: ProgressLine { bar },
            registered: true,
        }
    }

    /// A bar that is never drawn (its updates are kept, nothing is written).
    pub fn hidden(total: u64) -> Progress {
        let bar = ProgressBar::hidden();
        bar.set_length(total);
        Progress {
            line: ProgressLine { bar },
            registered: false,
        }
    }

    /// Whether the bar is drawn (stderr is a terminal and no other bar is shown).
    pub fn is_shown(&self) -> bool {
        self.registered
    }

    /// A handle for other threads.
    pub fn line(&self) -> ProgressLine {
        self.line.clone()
    }

    /// Sets how many units are done.
    pub fn set_position(&self, pos: u64) {
        self.line.set_position(pos);
    }

    /// Adds `n` units done.
    pub fn inc(&self, n: u64) {
        self.line.bar.inc(n);
    }

    /// Sets the text after the counts.
    pub fn set_message(&self, msg: String) {
        self.line.set_message(msg);
    }

    /// Prints `line` on stderr: above the bar when it is shown, as a plain line when not (the
    /// lines a command printed before it had a bar, one per case or scenario, stay in CI logs).
    pub fn note(&self, line: &str) {
        if self.registered {
            self.line.bar.println(line);
        } else {
            eprintln!("{line}");
        }
    }
}

impl ProgressLine {
    /// Sets how many units are done.
    pub fn set_position(&self, pos: u64) {
        self.bar.set_position(pos);
    }

    /// Sets the text after the counts.
    pub fn set_message(&self, msg: String) {
        self.bar.set_message(msg);
    }

    /// Units done.
    pub fn position(&self) -> u64 {
        self.bar.position()
    }

    /// Units in all.
    pub fn length(&self) -> u64 {
        self.bar.length().unwrap_or(0)
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if self.registered {
            let mut slot = shown();
            self.line.bar.finish_and_clear();
            *slot = None;
        }
    }
}

/// The `MakeWriter` for a `tracing` subscriber that writes to stderr: while a bar is shown, each
/// event is written with the bar cleared and redrawn after it.
#[derive(Clone, Copy, Debug, Default)]
pub struct LogWriter;

/// One event's writer, from [`LogWriter`].
#[derive(Debug)]
pub struct LogLine;

impl Write for LogLine {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        let slot = shown();
        match slot.as_ref() {
            Some(bar) => bar.suspend(|| std::io::stderr().write_all(bytes))?,
            None => std::io::stderr().write_all(bytes)?,
        }
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

impl<'a> MakeWriter<'a> for LogWriter {
    type Writer = LogLine;
    fn make_writer(&'a self) -> LogLine {
        LogLine
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_terminal_the_bar_is_hidden_and_counts() {
        // The test harness captures stderr: not a terminal.
        let p = Progress::new(10, "test");
        assert!(!p.is_shown());
        p.inc(3);
        p.set_position(7);
        assert_eq!(p.line().position(), 7);
        // A hidden bar does not take the slot: another command's bar could still be shown.
        assert!(shown().is_none());
        let mut w = LogWriter.make_writer();
        w.write_all(b"").unwrap();
    }
}
