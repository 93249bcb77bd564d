//! The console: lines to standard output and standard error that never panic.
//!
//! `println!` panics when standard output is a closed pipe (`spinetwin scan | head -1`),
//! which would end a scan in the middle, before its report and recording are written.
//! Rust ignores SIGPIPE, and we keep it so (a signal would end the scan just the same);
//! instead a write that fails marks its stream closed, later lines to it are dropped, and
//! the work goes on: a scan whose console went away still finishes, writes its report and
//! closes its recording.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);
static STDERR_CLOSED: AtomicBool = AtomicBool::new(false);

/// Write one formatted line to standard output (or standard error), dropping it and the
/// lines after it once the stream is gone.
pub fn line(to_stderr: bool, args: std::fmt::Arguments<'_>, newline: bool) {
    let closed = if to_stderr {
        &STDERR_CLOSED
    } else {
        &STDOUT_CLOSED
    };
    if closed.load(Ordering::Relaxed) {
        return;
    }
    let result = if to_stderr {
        let mut e = std::io::stderr().lock();
        e.write_fmt(args)
            .and_then(|()| if newline { e.write_all(b"\n") } else { Ok(()) })
    } else {
        let mut o = std::io::stdout().lock();
        o.write_fmt(args)
            .and_then(|()| if newline { o.write_all(b"\n") } else { Ok(()) })
            .and_then(|()| o.flush())
    };
    if result.is_err() {
        closed.store(true, Ordering::Relaxed);
    }
}

/// Whether standard output was found closed (a reader of a pipe went away).
#[cfg(test)]
pub fn stdout_closed() -> bool {
    STDOUT_CLOSED.load(Ordering::Relaxed)
}

/// `println!` that never panics (see the module).
macro_rules! outln {
    () => { $crate::console::line(false, format_args!(""), true) };
    ($($t:tt)*) => { $crate::console::line(false, format_args!($($t)*), true) };
}

/// `print!` that never panics.
macro_rules! out {
    ($($t:tt)*) => { $crate::console::line(false, format_args!($($t)*), false) };
}

/// `eprintln!` that never panics.
macro_rules! errln {
    ($($t:tt)*) => { $crate::console::line(true, format_args!($($t)*), true) };
}

pub(crate) use errln;

#[cfg(test)]
mod tests {
    #[test]
    fn lines_to_a_stream_are_formatted_without_panicking() {
        // Standard output under the test harness is captured or open: a line must go
        // through and leave the stream marked open.
        super::line(false, format_args!("console test {}", 1), true);
        assert!(!super::stdout_closed());
    }
}
