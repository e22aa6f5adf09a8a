//! Ctrl-C: the first one asks the run to stop (nothing is written under the final names;
//! outputs are only written, atomically, after the work is done); a second one exits at
//! once.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

static FLAG: AtomicBool = AtomicBool::new(false);
static INSTALLED: OnceLock<bool> = OnceLock::new();

/// The flag set by Ctrl-C (the handler is installed on first use).
pub fn flag() -> &'static AtomicBool {
    INSTALLED.get_or_init(|| {
        ctrlc::set_handler(|| {
            if FLAG.swap(true, Ordering::SeqCst) {
                // Second Ctrl-C: leave now. Temporary files are removed by the OS only if
                // they were never created, so say where they could be.
                eprintln!("\ninterrupted again: exiting; temporary '.tmp*' files may remain");
                std::process::exit(130);
            }
            eprintln!("\ninterrupted: stopping (Ctrl-C again to exit at once)");
        })
        .is_ok()
    });
    &FLAG
}
