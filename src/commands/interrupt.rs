//! Ctrl-C (SIGINT) and SIGTERM, for the whole of every command (the exit code is 128 + the
//! signal: 130 for Ctrl-C, 143 for SIGTERM):
//!
//! - before a run starts (reading, compiling, hoisting; every command without a run: `check`,
//!   `compile`, `linearize`, `codegen`, `qp`, `plot`), the first signal ends the command at
//!   once: nothing of it is worth keeping, and the files being written atomically (a results
//!   or JSON file's hidden `.<name>.<random>.tmp`) are deleted first;
//! - once a run has asked for the [`flag`] (`simulate`, `study`), the first signal stops the
//!   run at its next safe point, the next integrator step: a LINEARISE task or the
//!   initialisation under way finishes first, then the rows so far are written and the report
//!   printed;
//! - a second signal aborts at once, deleting the results files still being written
//!   ([`gmpc_runtime::discard_unfinished_files`]) so that no hidden `.tmp` stays behind.
//!
//! Only SIGKILL (which no process can catch) leaves one.
//!
//! Why a thread: the signals are delivered to a `signal-hook` iterator read on a thread of its
//! own, so no code of ours runs inside a signal handler, and setting the run's
//! [`Interrupt`] flag or printing is ordinary code. The handler is installed when the command
//! starts ([`install`]) and stays for the life of the process.

use gmpc_runtime::Interrupt;
use std::process::ExitCode;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// The first signal received (0: none).
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// A run has taken the [`flag`]: the first signal stops it instead of ending the process.
static RUNS: AtomicBool = AtomicBool::new(false);

/// Installs the handler at the start of a command (see the module docs); later calls do
/// nothing.
pub fn install() {
    handler();
}

/// The flag every run of this process checks; from this call on, the first signal stops the
/// runs at their next step instead of ending the process. `None` when the handler cannot be
/// installed (the signals keep their default action then).
pub fn flag() -> Option<Interrupt> {
    let flag = handler();
    RUNS.store(true, Ordering::SeqCst);
    flag
}

/// The handler's flag, installing the handler on the first call.
fn handler() -> Option<Interrupt> {
    static FLAG: OnceLock<Option<Interrupt>> = OnceLock::new();
    FLAG.get_or_init(install_handler).clone()
}

/// The signal that interrupted this process, if one did.
pub fn received() -> Option<i32> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The conventional exit code of a process stopped by `signal`: 128 + its number.
pub fn exit_code(signal: i32) -> ExitCode {
    ExitCode::from(u8::try_from(128 + signal).unwrap_or(u8::MAX))
}

/// The signal's usual name.
pub fn name(signal: i32) -> String {
    match signal {
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        s => format!("signal {s}"),
    }
}

/// What to do with `signal`: the first one asks the runs to stop (before any run: ends the
/// process), any later one aborts the process.
fn on_signal(flag: &Interrupt, signal: i32) {
    let first = RECEIVED
        .compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst)
        .is_ok();
    if first && !RUNS.load(Ordering::SeqCst) {
        let removed = gmpc_runtime::discard_unfinished_files();
        eprintln!("\n{}: interrupted{}", name(signal), deleted(removed));
        std::process::exit(128 + signal);
    }
    if first {
        flag.request();
        eprintln!(
            "\n{}: stopping the run at its next step and writing the results so far \
             (again to abort without them)",
            name(signal)
        );
        return;
    }
    let removed = gmpc_runtime::discard_unfinished_files();
    eprintln!("\n{}: aborted{}", name(signal), deleted(removed));
    std::process::exit(128 + signal);
}

/// `; N unfinished files deleted`, or nothing when none was.
fn deleted(removed: usize) -> String {
    if removed == 0 {
        return String::new();
    }
    format!(
        "; {} deleted",
        crate::render::plural(removed, "unfinished file", "unfinished files")
    )
}

#[cfg(unix)]
fn install_handler() -> Option<Interrupt> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = match signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("warning: Ctrl-C will end the run without its results: {e}");
            return None;
        }
    };
    let flag = Interrupt::new();
    let raised = flag.clone();
    let spawned = std::thread::Builder::new()
        .name("gmpc signals".into())
        .spawn(move || {
            for signal in signals.forever() {
                on_signal(&raised, signal);
            }
        });
    match spawned {
        Ok(_) => Some(flag),
        Err(e) => {
            eprintln!("warning: Ctrl-C will end the run without its results: {e}");
            None
        }
    }
}

#[cfg(not(unix))]
fn install_handler() -> Option<Interrupt> {
    None
}
