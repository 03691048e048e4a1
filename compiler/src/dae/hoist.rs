//! Parameter-only equations: the unknowns of a DAE whose values follow from the PARAMETERs
//! alone, and the rewrite that fixes them at their values.
//!
//! Why: a flowsheet with a fixed feed integrates the feed's flash (the `F.Feed.*` blocks of the
//! flash example: 120 of 283 unknowns) at every step — residuals, Jacobian columns, LU — although
//! those values never change during a run. Modelica compilers move such "parameter equations"
//! out of the simulation system; [`parameter_blocks`] finds them and
//! [`DaeSystem::with_fixed`] takes them out, once their values are known (the runtime solves
//! [`DaeSystem::parameter_subsystem`] for them with its initialisation Newton).
//!
//! **Which unknowns.** A block of the BLT order of `(x', z)` given `x, u` is *parameter-only*
//! when every leaf of its equations (IF conditions included) is a parameter, an unknown of the
//! block itself, or an unknown of an earlier parameter-only block: no state, no derivative, no
//! input, no `TIME`. The BLT order lists a block after every block it depends on, so one pass in
//! that order decides every block.
//!
//! **The rewrite keeps every id.** Each hoisted equation becomes the trivial residual `z − c`
//! (its matched unknown minus the value) and `c` replaces `z` in every other residual and in the
//! INITIAL equations, folded by the arena's builder (hash-consed, constant operations folded),
//! so the tape shrinks. The unknowns stay unknowns: `VarId`s, the unknown count, the slot
//! layout, the results columns and every reference of the PROCESS (RESET, CONTINUE UNTIL,
//! CONTROLLER) are unchanged, and the trivial rows decouple (unit Jacobian columns), so
//! colouring, LU and linearisation pay almost nothing for them. The hoisted variables' guesses
//! become their values, so the rewritten system's initialisation starts on its solution there.

use std::collections::HashMap;

use super::analysis::{Analysis, Unknown};
use super::reduce::substitute;
use super::{DaeSystem, VarKind};
use crate::expr::{ExprId, Leaf, VarId};
use crate::flat::Initial;

/// One parameter-only block: `unknowns[i]` is the unknown matched to `equations[i]` (indices
/// into [`DaeSystem::equations`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParameterBlock {
    /// The block's equations, ascending.
    pub equations: Vec<usize>,
    /// The algebraic unknowns the equations are solved for, position by position.
    pub unknowns: Vec<VarId>,
}

/// The parameter-only blocks of a DAE, in BLT (evaluation) order.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct ParameterBlocks {
    /// The blocks, each after every block it depends on.
    pub blocks: Vec<ParameterBlock>,
}

impl ParameterBlocks {
    /// Number of hoisted unknowns (equal to the number of hoisted equations).
    pub fn n_unknowns(&self) -> usize {
        self.blocks.iter().map(|b| b.unknowns.len()).sum()
    }

    /// Whether no unknown is parameter-only.
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// Every hoisted `(equation, unknown)` pair, block by block.
    pub fn pairs(&self) -> impl Iterator<Item = (usize, VarId)> + '_ {
        self.blocks
            .iter()
            .flat_map(|b| b.equations.iter().copied().zip(b.unknowns.iter().copied()))
    }
}

/// A hoisted unknown with its value: equation `equation` becomes `var − value`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedUnknown {
    /// The equation (index into [`DaeSystem::equations`]) that determined `var`.
    pub equation: usize,
    /// The algebraic unknown.
    pub var: VarId,
    /// Its value.
    pub value: f64,
}

/// Why [`DaeSystem::with_fixed`] refused its list (a caller's mistake, reported, not a panic).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FixError {
    /// An equation index past the end.
    #[error("equation {0} does not exist")]
    NoEquation(usize),
    /// A variable that is not an algebraic unknown of the DAE.
    #[error("`{0}` is not an algebraic unknown")]
    NotAlgebraic(String),
    /// The same equation or variable fixed twice.
    #[error("`{0}` is fixed twice (or its equation is)")]
    Twice(String),
    /// A NaN or infinite value.
    #[error("`{name}` would be fixed at {value}")]
    NotFinite {
        /// The variable.
        name: String,
        /// The value.
        value: f64,
    },
}

/// The parameter-only blocks of `dae` (module docs), from its structural `analysis`.
pub fn parameter_blocks(dae: &DaeSystem, analysis: &Analysis) -> ParameterBlocks {
    let mut hoisted = vec![false; dae.vars.len()];
    let mut in_block = vec![false; dae.vars.len()];
    let mut out = ParameterBlocks::default();
    for block in analysis.report.blocks.iter() {
        let unknowns: Vec<Unknown> = block
            .variables
            .iter()
            .map(|&c| analysis.unknown(c))
            .collect();
        let Some(vars) = unknowns
            .iter()
            .map(|u| match *u {
                Unknown::Algebraic(v) => Some(v),
                Unknown::Derivative(_) => None,
            })
            .collect::<Option<Vec<VarId>>>()
        else {
            continue;
        };
        for v in &vars {
            in_block[v.0 as usize] = true;
        }
        let roots: Vec<ExprId> = block
            .equations
            .iter()
            .map(|e| dae.equations[e.index()].residual)
            .collect();
        let parameter_only = dae.arena.leaves(&roots).into_iter().all(|leaf| match leaf {
            Leaf::Param(_) => true,
            Leaf::Var(v) => hoisted[v.0 as usize] || in_block[v.0 as usize],
            Leaf::Der(_) | Leaf::Time => false,
        });
        for v in &vars {
            in_block[v.0 as usize] = false;
        }
        if !parameter_only {
            continue;
        }
        for v in &vars {
            hoisted[v.0 as usize] = true;
        }
        out.blocks.push(ParameterBlock {
            equations: block.equations.iter().map(|e| e.index()).collect(),
            unknowns: vars,
        });
    }
    out
}

impl DaeSystem {
    /// The square system of the parameter-only `blocks` alone: their equations (ascending) in
    /// their unknowns (the algebraics, ascending), no states, no INITIAL section; the inputs and
    /// parameters are kept (so the layout is that of a DAE), the other variables appear in none
    /// of its equations.
    pub fn parameter_subsystem(&self, blocks: &ParameterBlocks) -> DaeSystem {
        let mut equations: Vec<usize> = blocks.pairs().map(|(e, _)| e).collect();
        equations.sort_unstable();
        let mut algebraics: Vec<VarId> = blocks.pairs().map(|(_, v)| v).collect();
        algebraics.sort_unstable();
        let mut kinds = self.kinds.clone();
        for &v in &algebraics {
            kinds[v.0 as usize] = VarKind::Algebraic;
        }
        DaeSystem {
            name: self.name.clone(),
            span: self.span,
            arena: self.arena.clone(),
            vars: self.vars.clone(),
            kinds,
            states: Vec::new(),
            algebraics,
            inputs: self.inputs.clone(),
            input_values: self.input_values.clone(),
            input_spans: self.input_spans.clone(),
            params: self.params.clone(),
            equations: equations
                .iter()
                .map(|&e| self.equations[e].clone())
                .collect(),
            initial: Initial::None,
            instances: self.instances.clone(),
            selectors: Vec::new(),
            transitions: Vec::new(),
        }
    }

    /// This DAE with each `fixed` unknown's equation replaced by `var − value` and `value`
    /// substituted for `var` in every other residual and INITIAL equation (module docs). The
    /// fixed variables keep their ids and stay algebraic unknowns; their guesses become the
    /// values.
    ///
    /// # Errors
    /// [`FixError`] when an entry names a missing equation, a non-algebraic variable, a
    /// variable or equation twice, or a non-finite value.
    pub fn with_fixed(&self, fixed: &[FixedUnknown]) -> Result<DaeSystem, FixError> {
        let mut out = self.clone();
        let mut row_value: HashMap<usize, (VarId, f64)> = HashMap::with_capacity(fixed.len());
        let mut constant_of: HashMap<VarId, ExprId> = HashMap::with_capacity(fixed.len());
        for f in fixed {
            let name = || self.vars.get(f.var.0 as usize).map(|v| v.name.clone());
            if f.equation >= self.equations.len() {
                return Err(FixError::NoEquation(f.equation));
            }
            let Some(var_name) = name() else {
                return Err(FixError::NotAlgebraic(format!("variable #{}", f.var.0)));
            };
            if self.kind(f.var) != VarKind::Algebraic {
                return Err(FixError::NotAlgebraic(var_name));
            }
            if !f.value.is_finite() {
                return Err(FixError::NotFinite {
                    name: var_name,
                    value: f.value,
                });
            }
            let c = out.arena.constant(f.value);
            if constant_of.insert(f.var, c).is_some()
                || row_value.insert(f.equation, (f.var, f.value)).is_some()
            {
                return Err(FixError::Twice(var_name));
            }
            out.vars[f.var.0 as usize].default = f.value;
        }
        let map = |leaf: Leaf| match leaf {
            Leaf::Var(v) => constant_of.get(&v).copied(),
            _ => None,
        };
        for (i, eq) in out.equations.iter_mut().enumerate() {
            eq.residual = match row_value.get(&i) {
                Some(&(v, _)) => {
                    let z = out.arena.var(v);
                    out.arena.sub(z, constant_of[&v])
                }
                None => substitute(&mut out.arena, eq.residual, &map),
            };
        }
        if let Initial::Equations(eqs) = &mut out.initial {
            for eq in eqs {
                eq.residual = substitute(&mut out.arena, eq.residual, &map);
            }
        }
        Ok(out)
    }
}
