//! Stopping a run cleanly on Ctrl-C (SIGINT) or SIGTERM.
//!
//! The first signal sets a flag that the run loops read before every step, so the run stops
//! at the next event boundary and writes its outputs whole, with `interrupted: true` in its
//! stats. A second signal exits at once with status 130: every output goes through the
//! atomic writer, so the only files an unfinished write leaves are its temporary ones, which
//! the handler removes first.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// Exit status of a run stopped by a signal (128 + SIGINT, as shells report Ctrl-C).
pub const EXIT_INTERRUPTED: u8 = 130;

static FLAG: OnceLock<Result<Arc<AtomicBool>, String>> = OnceLock::new();

/// Installs the process's SIGINT/SIGTERM handler (once; later calls return the same flag)
/// and returns the flag it sets.
pub fn install() -> Result<Arc<AtomicBool>, String> {
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let seen = flag.clone();
        ctrlc::set_handler(move || {
            if seen.swap(true, Ordering::SeqCst) {
                crate::output::remove_pending_temps();
                eprintln!("\nsecond interrupt: exiting now");
                std::process::exit(EXIT_INTERRUPTED as i32);
            }
            eprintln!(
                "\ninterrupt: stopping at the next event and writing the outputs \
                 (interrupt again to quit at once)"
            );
        })
        .map_err(|e| format!("cannot install the Ctrl-C handler: {e}"))?;
        Ok(flag)
    })
    .clone()
}

/// Whether `stop` (if any) has been set. One relaxed load: cheap enough for every step.
#[inline]
pub fn requested(stop: &Option<Arc<AtomicBool>>) -> bool {
    stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed))
}
