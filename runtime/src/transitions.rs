//! The `SWITCH TO` transitions of CASE equations: which are active and which fire.
//!
//! Why a table of its own: a selector is an input whose value is its state's index
//! (`gmpc_compiler::flatten` docs), so its CASE branches are ordinary IF modes; what the IF
//! machinery lacks is the *discrete* part — a transition is watched only while its selector is
//! in its source state, and when its condition becomes true the input changes. The condition's
//! comparisons are watched modes of [`CompiledDae`] (after the residual modes), so their
//! crossings are found by the same step scan and bracket search as IF comparisons
//! ([`crate::events::ModeWatch`]); this table turns their outcomes into the condition's value
//! (AND/OR/NOT compounds, from a small post-order program: no allocation when evaluated) and
//! applies the switch to the inputs.

use gmpc_compiler::expr::{CondId, Node};

use crate::SimError;
use crate::compiled::CompiledDae;

/// One operation of a condition's post-order program; operands are earlier positions.
#[derive(Clone, Copy, Debug)]
enum Step {
    /// The outcome of watched mode `k`.
    Compare(usize),
    And(usize, usize),
    Or(usize, usize),
    Not(usize),
    Const(bool),
}

/// One `SWITCH TO` transition.
#[derive(Debug)]
struct Transition {
    /// Position of the selector in the inputs `u`.
    input: usize,
    /// Source and target state values.
    from: f64,
    to: f64,
    program: Vec<Step>,
    /// `SWITCH TO name IF condition` with dotted names, for messages.
    text: String,
}

/// Every transition of a model, with the active set for the current inputs.
#[derive(Debug)]
pub(crate) struct Transitions {
    list: Vec<Transition>,
    /// Whether each transition's selector is in its source state (after [`Self::refresh`]).
    active: Vec<bool>,
    /// The transition owning each watched comparison past the residual modes.
    owner: Vec<usize>,
    n_residual: usize,
    /// Scratch of the program evaluation.
    scratch: Vec<bool>,
}

impl Transitions {
    /// The transitions of `model`'s DAE; their comparisons are its watched modes from
    /// [`CompiledDae::n_modes`] on, in the same order.
    pub(crate) fn new(model: &CompiledDae<'_>) -> Result<Self, SimError> {
        let dae = model.system();
        let n_residual = model.n_modes();
        let mut next = n_residual;
        let mut list = Vec::with_capacity(dae.transitions.len());
        let mut owner = Vec::new();
        let mut longest = 0;
        for (i, tr) in dae.transitions.iter().enumerate() {
            let input = dae
                .inputs
                .iter()
                .position(|&u| u == tr.selector)
                .ok_or_else(|| SimError::InvalidModel {
                    message: format!(
                        "selector `{}` of a SWITCH TO is not an input",
                        dae.var(tr.selector).name
                    ),
                })?;
            let first = next;
            let mut program = Vec::new();
            compile(model, tr.condition, &mut next, &mut program);
            if next > model.n_watched() {
                return Err(SimError::InvalidModel {
                    message: "the SWITCH TO comparisons are not watched modes".to_string(),
                });
            }
            owner.extend(std::iter::repeat_n(i, next - first));
            longest = longest.max(program.len());
            let states = dae
                .selectors
                .iter()
                .find(|s| s.var == tr.selector)
                .map(|s| s.states.as_slice())
                .unwrap_or_default();
            let state = |v: f64| {
                states
                    .get((v as usize).wrapping_sub(1))
                    .cloned()
                    .unwrap_or_else(|| format!("{v}"))
            };
            let condition: Vec<&str> = (first..next).map(|k| model.mode_text(k)).collect();
            list.push(Transition {
                input,
                from: tr.from,
                to: tr.to,
                program,
                text: format!(
                    "{}: SWITCH TO {} (from {}) IF {}",
                    dae.var(tr.selector).name,
                    state(tr.to),
                    state(tr.from),
                    condition.join(" … ")
                ),
            });
        }
        Ok(Self {
            active: vec![false; list.len()],
            list,
            owner,
            n_residual,
            scratch: vec![false; longest],
        })
    }

    /// Whether the model has no transitions.
    pub(crate) fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Recompute which transitions are active for the inputs `u`.
    pub(crate) fn refresh(&mut self, u: &[f64]) {
        for (a, t) in self.active.iter_mut().zip(&self.list) {
            *a = u[t.input] == t.from;
        }
    }

    /// Whether watched mode `k` (past the residual modes) belongs to an active transition.
    pub(crate) fn watches(&self, k: usize) -> bool {
        k >= self.n_residual && self.active[self.owner[k - self.n_residual]]
    }

    /// Whether an active transition's condition holds for the outcomes `truth`.
    pub(crate) fn any_holds(&mut self, truth: &[bool]) -> bool {
        (0..self.list.len()).any(|i| self.active[i] && self.holds(i, truth))
    }

    /// Fire every active transition whose condition holds (the first in source order per
    /// selector): its selector in `u` takes the target state. Returns the texts of those
    /// fired; the active set is then that of the new `u`.
    pub(crate) fn fire(&mut self, truth: &[bool], u: &mut [f64]) -> Vec<String> {
        let mut fired = Vec::new();
        let mut changed: Vec<usize> = Vec::new();
        for i in 0..self.list.len() {
            let input = self.list[i].input;
            if self.active[i] && !changed.contains(&input) && self.holds(i, truth) {
                u[input] = self.list[i].to;
                changed.push(input);
                fired.push(self.list[i].text.clone());
            }
        }
        self.refresh(u);
        fired
    }

    /// Texts of every transition, for a chattering message that names no mode.
    pub(crate) fn texts(&self) -> impl Iterator<Item = &str> {
        self.list.iter().map(|t| t.text.as_str())
    }

    fn holds(&mut self, i: usize, truth: &[bool]) -> bool {
        let program = &self.list[i].program;
        let v = &mut self.scratch;
        for (p, step) in program.iter().enumerate() {
            v[p] = match *step {
                Step::Compare(k) => truth[k],
                Step::And(a, b) => v[a] && v[b],
                Step::Or(a, b) => v[a] || v[b],
                Step::Not(a) => !v[a],
                Step::Const(b) => b,
            };
        }
        program.len().checked_sub(1).is_some_and(|last| v[last])
    }
}

/// Appends the post-order program of `c` to `out` (comparisons numbered from `*next` in the
/// order of `compiled::transition_comparisons`); returns the position of its result.
/// Recursion is bounded by the source's nesting (the parser's pre-scan limits it).
fn compile(model: &CompiledDae<'_>, c: CondId, next: &mut usize, out: &mut Vec<Step>) -> usize {
    let step = match model.system().arena.cond_node(c) {
        Node::Compare(..) => {
            *next += 1;
            Step::Compare(*next - 1)
        }
        Node::And(p, q) => {
            let a = compile(model, p, next, out);
            let b = compile(model, q, next, out);
            Step::And(a, b)
        }
        Node::Or(p, q) => {
            let a = compile(model, p, next, out);
            let b = compile(model, q, next, out);
            Step::Or(a, b)
        }
        Node::Not(p) => {
            let a = compile(model, p, next, out);
            Step::Not(a)
        }
        Node::Bool(b) => Step::Const(b),
        _ => Step::Const(false),
    };
    out.push(step);
    out.len() - 1
}
