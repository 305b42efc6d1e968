//! Stopping long work cleanly on SIGINT, SIGTERM and SIGHUP (Ctrl-C, `kill`, a closed
//! terminal; Ctrl-C, Ctrl-Break and closing the console on Windows).
//!
//! [`install`] sets one process-wide handler that raises a flag; every long loop of shoal
//! ([`crate::drive`] between control steps, `shoal check` between and within cases, the repro
//! pictures) looks at the flag and winds down: the run's status becomes `interrupted`, its
//! files are left whole, and the command exits with status 1. A second signal while it winds
//! down is ignored (the outputs are being written).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// The process-wide interrupt flag, raised by SIGINT, SIGTERM or SIGHUP from now on (the
/// handler is installed on the first call; later calls return the same flag).
pub fn install() -> Arc<AtomicBool> {
    Arc::clone(FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let raised = Arc::clone(&flag);
        if let Err(e) = ctrlc::set_handler(move || raised.store(true, Ordering::SeqCst)) {
            tracing::warn!(error = %e, "cannot catch Ctrl-C / SIGTERM: a signal will kill the run");
        }
        flag
    }))
}

/// True once a signal has raised the flag (false when [`install`] was never called).
pub fn raised() -> bool {
    FLAG.get().is_some_and(|f| f.load(Ordering::SeqCst))
}

/// True when `flag` is given and raised.
pub fn is_raised(flag: Option<&AtomicBool>) -> bool {
    flag.is_some_and(|f| f.load(Ordering::SeqCst))
}
