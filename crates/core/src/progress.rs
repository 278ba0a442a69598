//! How far a long loop is, as the `log` crate does for messages: the loop reports its position
//! ([`advance`]), the program that runs it decides how to show it (the command line: a bar with
//! the rate and the time left on a terminal, periodic lines with `-v`, nothing with `--quiet`).
//! Without an installed [`Sink`] a report costs one atomic load. Progress never changes a
//! result: the loops only read their own counters to report it.

use std::sync::OnceLock;

/// Where progress goes. `done` and `total` are in `unit` (steps, or seconds of simulated time).
pub trait Sink: Send + Sync {
    fn advance(&self, task: &str, done: f64, total: f64, unit: &str);
    /// The task is over (its bar is cleared).
    fn finish(&self, task: &str);
}

static SINK: OnceLock<Box<dyn Sink>> = OnceLock::new();

/// Installs the process's sink; false if one was installed before (the first one stays).
pub fn set_sink(sink: Box<dyn Sink>) -> bool {
    SINK.set(sink).is_ok()
}

/// `task` has done `done` of `total` `unit`.
pub fn advance(task: &str, done: f64, total: f64, unit: &str) {
    if let Some(s) = SINK.get() {
        s.advance(task, done, total, unit);
    }
}

/// `task` is over.
pub fn finish(task: &str) {
    if let Some(s) = SINK.get() {
        s.finish(task);
    }
}
