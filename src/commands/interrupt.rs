//! Ctrl-C (SIGINT) and SIGTERM during a run: the first stops the run at its next integrator
//! step (the rows so far are written, the report printed, the exit code is 128 + the signal:
//! 130 for Ctrl-C, 143 for SIGTERM); a second one aborts at once, deleting the results files
//! still being written ([`gmpc_runtime::discard_unfinished_files`]) so that no hidden
//! `.<name>.<random>.tmp` stays behind. Only SIGKILL (which no process can catch) leaves one.
//!
//! Why a thread: the signals are delivered to a `signal-hook` iterator read on a thread of its
//! own, so no code of ours runs inside a signal handler, and setting the run's
//! [`Interrupt`] flag or printing is ordinary code. The handler is installed when the first run
//! starts (after compiling: a Ctrl-C while compiling ends the process as usual) and stays for
//! the life of the process.

use gmpc_runtime::Interrupt;
use std::process::ExitCode;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicI32, Ordering};

/// The first signal received (0: none).
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// The flag every run of this process checks, with the signal handler installed on the first
/// call; `None` when it cannot be installed (the signals keep their default action then).
pub fn flag() -> Option<Interrupt> {
    static FLAG: OnceLock<Option<Interrupt>> = OnceLock::new();
    FLAG.get_or_init(install).clone()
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

/// What to do with `signal`: the first one asks the runs to stop, any later one aborts the
/// process.
fn on_signal(flag: &Interrupt, signal: i32) {
    if RECEIVED
        .compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst)
        .is_ok()
    {
        flag.request();
        eprintln!(
            "\n{}: stopping the run at its next step and writing the results so far \
             (again to abort without them)",
            name(signal)
        );
        return;
    }
    let removed = gmpc_runtime::discard_unfinished_files();
    eprintln!(
        "\n{}: aborted; {removed} unfinished results file(s) deleted",
        name(signal)
    );
    std::process::exit(128 + signal);
}

#[cfg(unix)]
fn install() -> Option<Interrupt> {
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
fn install() -> Option<Interrupt> {
    None
}
