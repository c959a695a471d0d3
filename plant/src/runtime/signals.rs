//! SIGTERM and SIGINT: the plant ends the mission cleanly instead of dying mid-tick.

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by SIGTERM/SIGINT: the plant ends the mission cleanly (trajectory flushed, `stopped`
/// and `finished` logged, the orchestrator told).
pub static STOP_SIGNAL: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP_SIGNAL.store(true, Ordering::SeqCst);
}

/// Installs the SIGTERM/SIGINT handler of the plant process.
pub fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}
