//! Stopping a run between chunks, with its checkpoint intact.
//!
//! SIGINT (Ctrl-C) and SIGTERM (what Slurm sends on preemption, time limit,
//! `scancel` and requeue, before SIGKILL after its grace time) both ask the
//! run to stop after the current chunk; a second signal ends the process at
//! once. The engine reports the stop as the typed error [`Interrupted`]; the
//! process then exits with 128 + the signal's number, the shell's
//! convention: 130 after SIGINT, 143 after SIGTERM.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// The run stopped between chunks because it was asked to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interrupted;

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match received() {
            Some(s) => write!(f, "interrupted by {}", name(s)),
            None => write!(f, "interrupted"),
        }
    }
}

impl std::error::Error for Interrupted {}

/// The first signal received, 0 for none.
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// The signal that stopped the run, if one did.
pub fn received() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The exit status of an interrupted run: 128 + the signal (130 when the
/// stop came from elsewhere, e.g. a library caller's flag).
pub fn exit_status() -> i32 {
    128 + received().unwrap_or(signal_hook::consts::SIGINT)
}

fn name(sig: i32) -> &'static str {
    match sig {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        _ => "a signal",
    }
}

/// Installs the handler (once per process) and returns the flag the engine
/// polls between chunks.
pub fn flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        use signal_hook::consts::{SIGINT, SIGTERM};
        match signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) {
            Ok(mut signals) => {
                std::thread::spawn(move || {
                    for sig in signals.forever() {
                        if f.swap(true, Ordering::SeqCst) {
                            std::process::exit(128 + sig);
                        }
                        SIGNAL.store(sig, Ordering::SeqCst);
                        eprintln!(
                            "\n{}: stopping after the current chunk, the checkpoint kept (send it again to quit at once)",
                            name(sig)
                        );
                    }
                });
            }
            Err(e) => eprintln!("warning: no signal handler ({e}): an interrupt loses the current block"),
        }
        flag
    })
    .clone()
}
