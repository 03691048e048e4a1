//! Every pest parse of this crate goes through [`parse`], which scopes pest's error-detail switch
//! to the parse.
//!
//! Why: `pest::set_error_detail` is one process-wide flag, read when a parse starts. The
//! recovering driver needs it on (its "expected …" lists name the literal tokens, `'='`, `END`,
//! from pest's detailed attempts); every other pest parse needs it off (it slows a parse by about
//! 60 %, and a whole-file error built with it would read differently). Setting it around a parse
//! let two threads flip it under each other, so one thread's messages depended on what another
//! thread parsed. Here the flag is a shared resource with two modes: a parse holds the mode it
//! needs for its duration; parses in the same mode run concurrently, a parse in the other mode
//! waits until they have finished (and, once one waits, newcomers in the current mode wait behind
//! it, so neither mode starves). Guards are never nested (each covers one pest call), so waiting
//! cannot deadlock. This module is the only caller of `pest::set_error_detail`.

use super::{GpmParser, Rule};
use pest::Parser as _;
use pest::iterators::Pairs;
use std::sync::{Condvar, Mutex, MutexGuard, PoisonError};

/// The mode the flag is in and who holds or wants it.
struct State {
    /// The value pest's flag has (false at start, as pest's default).
    detail: bool,
    /// Parses running in mode `detail`.
    active: usize,
    /// Parses waiting for mode false and for mode true.
    waiting: [usize; 2],
}

static STATE: Mutex<State> = Mutex::new(State {
    detail: false,
    active: 0,
    waiting: [0, 0],
});
static CHANGED: Condvar = Condvar::new();

fn lock() -> MutexGuard<'static, State> {
    // The state is consistent between statements (a panic cannot leave it half-updated).
    STATE.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Holds pest's flag in one mode while alive.
struct Hold;

impl Hold {
    fn acquire(detail: bool) -> Hold {
        let mut s = lock();
        let may_enter = |s: &State| {
            s.active == 0 || (s.detail == detail && s.waiting[usize::from(!detail)] == 0)
        };
        if !may_enter(&s) {
            s.waiting[usize::from(detail)] += 1;
            while !may_enter(&s) {
                s = CHANGED.wait(s).unwrap_or_else(PoisonError::into_inner);
            }
            s.waiting[usize::from(detail)] -= 1;
        }
        if s.active == 0 && s.detail != detail {
            pest::set_error_detail(detail);
            s.detail = detail;
        }
        s.active += 1;
        Hold
    }
}

impl Drop for Hold {
    fn drop(&mut self) {
        let mut s = lock();
        s.active -= 1;
        if s.active == 0 {
            CHANGED.notify_all();
        }
    }
}

/// `GpmParser::parse(rule, text)` with pest's error detail on (`detail`) or off for exactly
/// this parse, whatever other threads parse meanwhile.
pub(crate) fn parse(
    rule: Rule,
    text: &str,
    detail: bool,
) -> Result<Pairs<'_, Rule>, pest::error::Error<Rule>> {
    let _hold = Hold::acquire(detail);
    GpmParser::parse(rule, text)
}
