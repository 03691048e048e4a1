//! Flattening: one PROCESS of a [`Library`] → a [`FlatModel`].
//!
//! Why one pass over instances: a model's meaning depends on where it is instantiated (parameter
//! values from SETs, array sizes from INTEGER parameters), so each UNIT is instantiated with its
//! own scope and its equations are lowered straight into the shared [`ExprArena`] as scalar
//! residuals. The passes, per instance (parents before children):
//!
//! 1. SET targets of the instance's models are recorded as parameter overrides (an outer SET —
//!    PROCESS over enclosing model over own model — wins; values are evaluated when used);
//! 2. PARAMETERs are bound (override, else DEFAULT), REAL ones become symbolic parameters,
//!    INTEGER and LOGICAL ones constants (they are structural: array sizes, FOR ranges, IF);
//! 3. VARIABLEs and PORT members become scalar flat variables (`P.R101.T`, `Drum.x(3)`, the
//!    members of every port of a port array: `M.In(2).F`);
//! 4. UNITs are instantiated recursively (arrays element by element);
//! 5. EQUATIONs are lowered: FOR unrolled, SIGMA/PRODUCT reduced (also over the units of a
//!    unit array, `SIGMA(T.q)`), WITHIN rescoped, IF kept as
//!    switched residuals (`Select`) with equal branch counts;
//! 6. TOPOLOGY connections become member-wise equalities after direction and type checks
//!    (FOR loops unrolled, connections over whole unit and port arrays element by element,
//!    [`topology`]); at the end, every element of an INLET port array must be connected or
//!    have an ASSIGNed member (`E127`).
//!
//! Then the PROCESS sections (ASSIGN, PRESET, INITIAL, SOLUTIONPARAMETERS, CONTROLLER, SCHEDULE)
//! are resolved to flat ids ([`process`]). Errors are collected (many per run) as `E1xx`
//! diagnostics at source spans; a model with errors yields no [`FlatModel`].

pub mod dimensions;
mod equations;
mod instantiate;
mod lower;
mod over_units;
mod process;
mod scope;
mod selectors;
mod topology;

pub use dimensions::check_units;
pub use process::SOLUTION_PARAMETER_KEYS;

use crate::expr::ExprArena;
use crate::flat::{FlatEq, FlatInstance, FlatModel, FlatParam, FlatVar, Initial, Procedure};
use crate::library::Library;
use crate::resolve::{Declarations, codes as rcodes};
use gmpc_lang::ast::{Model, Process};
use gmpc_lang::{Code, Diagnostic};
use scope::{InstanceData, Override};
use std::collections::HashMap;

/// Diagnostic codes of flattening (`E101`–`E105` are in [`crate::resolve::codes`]).
pub mod codes {
    use gmpc_lang::Code;
    /// A parameter has neither a SET nor a DEFAULT.
    pub const PARAMETER_WITHOUT_VALUE: Code = Code("E106");
    /// A model instantiates itself (directly or through its units).
    pub const RECURSIVE_INSTANCE: Code = Code("E107");
    /// Array shapes that do not fit (array where a scalar is expected, different sizes).
    pub const SHAPE_MISMATCH: Code = Code("E108");
    /// An expression that must be known at compile time is not (e.g. uses a variable).
    pub const NOT_CONSTANT: Code = Code("E109");
    /// A condition used as a number, or a number as a condition.
    pub const NOT_A_NUMBER: Code = Code("E110");
    /// A built-in function called with the wrong number of arguments, or `OLD` outside RESET.
    pub const BAD_CALL: Code = Code("E111");
    /// `$` applied to something that is not a variable.
    pub const DERIVATIVE_OF_NON_VARIABLE: Code = Code("E112");
    /// Division by a literal (constant) zero.
    pub const DIVISION_BY_ZERO: Code = Code("E113");
    /// A wrong number of indices, an index that is not an integer, or out of range.
    pub const BAD_INDEX: Code = Code("E114");
    /// A FOR range (or array size) that is not an integer, or a zero STEP.
    pub const NON_INTEGER_RANGE: Code = Code("E115");
    /// The branches of an IF hold different numbers of scalar equations.
    pub const IF_BRANCH_COUNT: Code = Code("E116");
    /// A connection that is not from an OUTLET to an INLET.
    pub const CONNECTION_DIRECTION: Code = Code("E117");
    /// A connection between ports of different PORT_TYPEs.
    pub const PORT_TYPE_MISMATCH: Code = Code("E118");
    /// A port connected twice (one OUTLET to one INLET).
    pub const PORT_CONNECTED_TWICE: Code = Code("E119");
    /// A variable ASSIGNed twice.
    pub const ASSIGNED_TWICE: Code = Code("E120");
    /// RESET, MANIPULATED, DISTURBANCE or LINEARISE INPUTS name a variable that is not ASSIGNed.
    pub const NOT_ASSIGNED: Code = Code("E121");
    /// An unknown SOLUTIONPARAMETERS key.
    pub const UNKNOWN_SOLUTION_PARAMETER: Code = Code("E122");
    /// A SET whose target does not exist.
    pub const UNUSED_SET: Code = Code("E123");
    /// A value of the wrong kind (e.g. a string where a number is needed).
    pub const BAD_VALUE: Code = Code("E124");
    /// An unknown controller name (ACTIVATE, DEACTIVATE, RESET of a target).
    pub const UNKNOWN_CONTROLLER: Code = Code("E125");
    /// An ASSIGNed value outside the LOWER/UPPER bounds of its variable's type.
    pub const ASSIGN_OUT_OF_BOUNDS: Code = Code("E126");
    /// An element of an INLET port array neither connected nor with an ASSIGNed member.
    pub const OPEN_INLET_ELEMENT: Code = Code("E127");
    /// The WHEN branches of a CASE hold different numbers of scalar equations.
    pub const CASE_BRANCH_COUNT: Code = Code("E132");
    /// A name that is not a state of the selector (WHEN, SWITCH TO, DEFAULT, INITIALSELECTOR,
    /// RESET).
    pub const UNKNOWN_STATE: Code = Code("E133");
    /// CASE or INITIALSELECTOR over something that is not a SELECTOR.
    pub const NOT_A_SELECTOR: Code = Code("E134");
    /// A selector used where it cannot be: as a value, ASSIGNed, PRESET, manipulated; a CASE
    /// with a state missing or twice; a SWITCH TO inside an IF or a nested CASE.
    pub const SELECTOR_MISUSE: Code = Code("E135");

    /// Every E1xx code with a one-line description, for documentation and tidy tests.
    pub const ALL: &[(Code, &str)] = &[
        (crate::library::UNKNOWN_USE, "imported file not found"),
        (
            crate::resolve::codes::UNDEFINED_NAME,
            "undefined name (with did-you-mean)",
        ),
        (crate::resolve::codes::DUPLICATE, "name declared twice"),
        (crate::resolve::codes::CYCLIC_EXTENDS, "cyclic EXTENDS"),
        (crate::resolve::codes::NO_PROCESS, "no such PROCESS"),
        (crate::resolve::codes::WRONG_KIND, "name of the wrong kind"),
        (PARAMETER_WITHOUT_VALUE, "parameter without SET or DEFAULT"),
        (RECURSIVE_INSTANCE, "model instantiates itself"),
        (SHAPE_MISMATCH, "array shapes do not fit"),
        (NOT_CONSTANT, "expression must be known at compile time"),
        (NOT_A_NUMBER, "condition used as a number or vice versa"),
        (
            BAD_CALL,
            "wrong arguments to a built-in, or OLD outside RESET",
        ),
        (
            DERIVATIVE_OF_NON_VARIABLE,
            "$ of something that is not a variable",
        ),
        (DIVISION_BY_ZERO, "division by a literal zero"),
        (BAD_INDEX, "bad array index"),
        (NON_INTEGER_RANGE, "FOR range or array size not an integer"),
        (
            IF_BRANCH_COUNT,
            "IF branches with different equation counts",
        ),
        (CONNECTION_DIRECTION, "connection not OUTLET -> INLET"),
        (PORT_TYPE_MISMATCH, "connected ports of different types"),
        (PORT_CONNECTED_TWICE, "port connected twice"),
        (ASSIGNED_TWICE, "variable ASSIGNed twice"),
        (NOT_ASSIGNED, "variable must be ASSIGNed"),
        (UNKNOWN_SOLUTION_PARAMETER, "unknown SOLUTIONPARAMETERS key"),
        (UNUSED_SET, "SET target does not exist"),
        (BAD_VALUE, "value of the wrong kind"),
        (UNKNOWN_CONTROLLER, "unknown controller"),
        (
            ASSIGN_OUT_OF_BOUNDS,
            "ASSIGNed value outside the variable's bounds",
        ),
        (
            OPEN_INLET_ELEMENT,
            "inlet of a port array neither connected nor ASSIGNed",
        ),
        (
            CASE_BRANCH_COUNT,
            "CASE branches with different equation counts",
        ),
        (UNKNOWN_STATE, "not a state of the selector"),
        (
            NOT_A_SELECTOR,
            "CASE or INITIALSELECTOR over a non-selector",
        ),
        (SELECTOR_MISUSE, "selector used where it cannot be"),
        (
            super::dimensions::BAD_UNIT,
            "unit string that does not parse",
        ),
        (
            super::dimensions::UNIT_MISMATCH,
            "dimension mismatch in an equation or RESET",
        ),
    ];
}

/// Flattens the PROCESS named `process` (or the only/last one when `None`).
///
/// # Errors
/// Every resolution and flattening diagnostic found (`E1xx`), when any is an error.
pub fn flatten(library: &Library, process: Option<&str>) -> Result<FlatModel, Vec<Diagnostic>> {
    let mut diags = library.use_diagnostics();
    let decls = Declarations::collect(library, &mut diags);
    let Some(proc_ast) = select_process(library, &decls, process, &mut diags) else {
        return Err(diags);
    };
    let mut flattener = Flattener::new(&decls, diags);
    flattener.check_all_extends();
    flattener.process(proc_ast);
    flattener.finish(proc_ast)
}

fn select_process<'a>(
    library: &Library,
    decls: &Declarations<'a>,
    wanted: Option<&str>,
    diags: &mut Vec<Diagnostic>,
) -> Option<&'a Process> {
    match wanted {
        Some(name) => match decls.processes.get(name) {
            Some(p) => Some(*p),
            None => {
                let mut d = crate::resolve::undefined(
                    "process",
                    name,
                    library.origin(),
                    decls.processes.keys().copied(),
                );
                d.code = rcodes::NO_PROCESS;
                if d.hint.is_none() {
                    let names: Vec<String> =
                        decls.processes.keys().map(|n| format!("`{n}`")).collect();
                    d = d.with_hint(if names.is_empty() {
                        "the file declares no PROCESS".to_string()
                    } else {
                        format!("the file declares {}", names.join(", "))
                    });
                }
                diags.push(d);
                None
            }
        },
        None => match decls.processes.last() {
            Some((_, p)) => Some(*p),
            None => {
                diags.push(
                    Diagnostic::error(
                        rcodes::NO_PROCESS,
                        library.origin(),
                        "no PROCESS to compile",
                    )
                    .with_hint("a file needs a PROCESS that instantiates its models"),
                );
                None
            }
        },
    }
}

/// The state of one flattening run.
pub(crate) struct Flattener<'a> {
    decls: &'a Declarations<'a>,
    diags: Vec<Diagnostic>,
    arena: ExprArena,
    vars: Vec<FlatVar>,
    params: Vec<FlatParam>,
    eqs: Vec<FlatEq>,
    flat_instances: Vec<FlatInstance>,
    instances: Vec<InstanceData>,
    overrides: HashMap<String, Override<'a>>,
    connected: HashMap<String, gmpc_lang::Span>,
    /// The INLET port arrays declared, for the unconnected-element check at the end.
    inlet_arrays: Vec<topology::InletArray>,
    chains: HashMap<usize, Vec<&'a Model>>,
    initial: Initial,
    procedure: Procedure,
    assigned: Vec<crate::flat::FlatSpec>,
    presets: Vec<crate::flat::FlatSpec>,
    value_checks: Vec<crate::flat::ValueCheck>,
    /// How many SIGMA/PRODUCT operands are being lowered: inside one, a unit array without an
    /// index stands for all of its units ([`over_units`]).
    reductions: u32,
    /// The selectors declared, their INITIALSELECTOR values, and the SWITCH TO transitions
    /// ([`selectors`]).
    selectors: Vec<crate::flat::FlatSelector>,
    initial_selectors: HashMap<crate::expr::VarId, gmpc_lang::Span>,
    transitions: Vec<crate::flat::FlatTransition>,
    /// How many IF and CASE bodies are being lowered (a SWITCH TO is refused inside them).
    switched_depth: u32,
    /// Full names of members whose declaration failed (an undefined model, TYPE or PORT_TYPE):
    /// already diagnosed, so uses of them and SETs below them report nothing more.
    broken: std::collections::HashSet<String>,
}

impl<'a> Flattener<'a> {
    fn new(decls: &'a Declarations<'a>, diags: Vec<Diagnostic>) -> Flattener<'a> {
        Flattener {
            decls,
            diags,
            arena: ExprArena::new(),
            vars: Vec::new(),
            params: Vec::new(),
            eqs: Vec::new(),
            flat_instances: Vec::new(),
            instances: Vec::new(),
            overrides: HashMap::new(),
            connected: HashMap::new(),
            inlet_arrays: Vec::new(),
            chains: HashMap::new(),
            initial: Initial::None,
            procedure: Procedure::default(),
            assigned: Vec::new(),
            presets: Vec::new(),
            value_checks: Vec::new(),
            reductions: 0,
            selectors: Vec::new(),
            initial_selectors: HashMap::new(),
            transitions: Vec::new(),
            switched_depth: 0,
            broken: std::collections::HashSet::new(),
        }
    }

    /// Diagnoses every cyclic or broken EXTENDS once, whether or not the model is instantiated.
    fn check_all_extends(&mut self) {
        let models: Vec<&'a Model> = self.decls.models.values().copied().collect();
        for m in models {
            self.chain(m);
        }
    }

    /// The EXTENDS chain of `m` (base first), computed and diagnosed once.
    fn chain(&mut self, m: &'a Model) -> Vec<&'a Model> {
        let key = std::ptr::from_ref(m) as usize;
        if let Some(c) = self.chains.get(&key) {
            return c.clone();
        }
        let c = self.decls.chain(m, &mut self.diags);
        self.chains.insert(key, c.clone());
        c
    }

    fn error(&mut self, code: Code, span: gmpc_lang::Span, message: impl Into<String>) {
        self.diags.push(Diagnostic::error(code, span, message));
    }

    fn push(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    /// Records `value` (an expression of scope `scope`) for the unit check when it involves
    /// parameters (a bare number is a value in the target's unit and always fits).
    fn record_value_check(
        &mut self,
        target: crate::flat::ValueTarget,
        scope: u32,
        value: &gmpc_lang::ast::Expr,
        span: gmpc_lang::Span,
    ) {
        if matches!(value.kind, gmpc_lang::ast::ExprKind::Number(_)) {
            return;
        }
        let ctx = lower::Ctx {
            scope,
            loops: &[],
            mode: lower::Mode::Equation,
        };
        if let Some(e) = self.lower_scalar(&ctx, value)
            && self.arena.as_constant(e).is_none()
        {
            self.value_checks.push(crate::flat::ValueCheck {
                target,
                value: e,
                span,
            });
        }
    }

    fn finish(mut self, proc_ast: &Process) -> Result<FlatModel, Vec<Diagnostic>> {
        self.check_inlet_arrays();
        self.report_unused_sets();
        if self.diags.iter().any(Diagnostic::is_error) {
            self.diags
                .sort_by_key(|d| (d.primary.span.file, d.primary.span.start, d.code));
            return Err(self.diags);
        }
        Ok(FlatModel {
            name: proc_ast.name.name.clone(),
            span: proc_ast.name.span,
            arena: self.arena,
            vars: self.vars,
            params: self.params,
            eqs: self.eqs,
            instances: self.flat_instances,
            assigned: self.assigned,
            presets: self.presets,
            initial: self.initial,
            procedure: self.procedure,
            value_checks: self.value_checks,
            selectors: self.selectors,
            transitions: self.transitions,
        })
    }

    /// Whether `name` (a full dotted name) is, or lies below, a member whose declaration failed.
    fn below_broken(&self, name: &str) -> bool {
        self.broken.iter().any(|b| {
            name.strip_prefix(b.as_str())
                .is_some_and(|rest| rest.is_empty() || rest.starts_with(['.', '(']))
        })
    }

    fn report_unused_sets(&mut self) {
        let mut unused: Vec<(&String, &Override<'a>)> =
            self.overrides.iter().filter(|(_, o)| !o.used).collect();
        unused.sort_by_key(|(_, o)| (o.span.file, o.span.start));
        let found: Vec<Diagnostic> = unused
            .into_iter()
            .filter(|(name, _)| !self.below_broken(name))
            .map(|(name, o)| {
                let d = Diagnostic::error(
                    codes::UNUSED_SET,
                    o.target_span,
                    format!("SET target `{name}` is not a parameter"),
                );
                self.unused_set_help(d, name)
            })
            .collect();
        self.diags.extend(found);
    }

    /// Label and hint of `E123` for SET target `name` (a full dotted name): a variable is to be
    /// ASSIGNed; otherwise the closest parameter of the same unit.
    fn unused_set_help(&self, d: Diagnostic, name: &str) -> Diagnostic {
        let (owner, last) = name.rsplit_once('.').unwrap_or(("", name));
        let last = last.split('(').next().unwrap_or(last);
        let Some(data) = self.instances.iter().find(|i| i.name == owner) else {
            return d.with_label("no parameter of this name");
        };
        match data.members.get(last) {
            Some((scope::Member::Var(_), _)) => d.with_label("a variable").with_hint(format!(
                "SET gives parameters their values; fix `{name}` as an input with \
                 ASSIGN, or give it a starting guess with PRESET"
            )),
            Some((m, _)) => d.with_label(format!("a {}", m.kind_name())),
            None => {
                let params = data.members.iter().filter_map(|(n, (m, _))| {
                    matches!(m, scope::Member::Param { .. }).then_some(n.as_str())
                });
                let d = d.with_label("no parameter of this name");
                match crate::resolve::did_you_mean(last, params) {
                    Some(best) => d.with_hint(format!("did you mean `{best}`?")),
                    None => d,
                }
            }
        }
    }
}
