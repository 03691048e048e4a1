//! The unit check of a flat model: every equation (and INITIAL equation) and every RESET value is
//! dimension-checked with the units engine ([`crate::units`]), which sees the arena through the
//! [`DimensionalExpr`] view below.
//!
//! Conventions (language item 1): a variable or parameter has the dimension of its unit string
//! (none: dimensionless); literals are dimensionless, except `0`, which fits any dimension; `$x`
//! has the dimension of `x` per second (only dimensions are compared, not scales, so `1/min`
//! rates fit `$x`). An equation one side of which is a bare number (`M = 1`) gives a value in the
//! other side's unit, so it always fits. Values of SET, ASSIGN, PRESET and RESET are numbers in the target's declared
//! unit, so a bare literal always fits; a value that involves variables or parameters (a RESET,
//! a SET or DEFAULT of a REAL parameter, an ASSIGN or PRESET) must have the target's dimension.
//! `SOLUTIONPARAMETERS UnitCheck := "warn"` turns errors into warnings, `"off"` skips the check.

use crate::expr::{BinaryOp, ExprArena, ExprId, Leaf, Node, UnaryOp};
use crate::flat::{FlatModel, FlatTask, Initial, ResetTarget, SolutionValue, ValueTarget};
use crate::units::{DimNode, Dimension, DimensionError, DimensionalExpr, Function, Unit};
use gmpc_lang::{Code, Diagnostic, Severity, Span};
use std::collections::HashMap;

/// A unit string that does not parse.
pub const BAD_UNIT: Code = Code("E130");
/// The two sides of an equation (or a RESET) have different dimensions, or a function argument
/// that must be dimensionless is not.
pub const UNIT_MISMATCH: Code = Code("E131");

/// The arena seen by the dimension engine.
struct View<'a> {
    arena: &'a ExprArena,
    var_dims: &'a [Dimension],
    der_dims: &'a [Dimension],
    param_dims: &'a [Dimension],
    param_values: &'a [f64],
    /// For `PowI(a, n)`: the constant node `n`.
    exponents: &'a HashMap<u32, ExprId>,
    /// For binary MIN/MAX: both operands, contiguous.
    pairs: &'a HashMap<u32, [ExprId; 2]>,
    /// RESET values: a literal added to or subtracted from a quantity takes its dimension.
    literals_fit: bool,
}

impl DimensionalExpr for View<'_> {
    type Id = ExprId;

    fn node(&self, id: ExprId) -> DimNode<'_, ExprId> {
        match &self.arena.nodes()[id.index()] {
            Node::Const(c) => DimNode::Number(c.value()),
            Node::Leaf(Leaf::Var(v)) => DimNode::Quantity {
                dimension: self.var_dims[v.0 as usize],
                value: None,
            },
            Node::Leaf(Leaf::Der(v)) => DimNode::Quantity {
                dimension: self.der_dims[v.0 as usize],
                value: None,
            },
            Node::Leaf(Leaf::Param(p)) => DimNode::Quantity {
                dimension: self.param_dims[p.0 as usize],
                value: Some(self.param_values[p.0 as usize]),
            },
            Node::Leaf(Leaf::Time) => DimNode::Time,
            Node::Unary(UnaryOp::Neg, a) => DimNode::Neg(*a),
            Node::Unary(op, a) => DimNode::Call(function(*op), std::slice::from_ref(a)),
            // In values given in the target's unit, a literal added to a quantity takes its unit.
            Node::Binary(BinaryOp::Add | BinaryOp::Sub, a, b)
                if self.literals_fit && self.arena.as_constant(*b).is_some() =>
            {
                DimNode::Call(Function::Abs, std::slice::from_ref(a))
            }
            Node::Binary(BinaryOp::Add | BinaryOp::Sub, a, b)
                if self.literals_fit && self.arena.as_constant(*a).is_some() =>
            {
                DimNode::Call(Function::Abs, std::slice::from_ref(b))
            }
            Node::Binary(op, a, b) => match op {
                BinaryOp::Add => DimNode::Add(*a, *b),
                BinaryOp::Sub => DimNode::Sub(*a, *b),
                BinaryOp::Mul => DimNode::Mul(*a, *b),
                BinaryOp::Div => DimNode::Div(*a, *b),
                BinaryOp::Pow => DimNode::Pow(*a, *b),
                BinaryOp::Min => DimNode::Call(Function::Min, &self.pairs[&id.0]),
                BinaryOp::Max => DimNode::Call(Function::Max, &self.pairs[&id.0]),
            },
            Node::PowI(a, _) => DimNode::Pow(*a, self.exponents[&id.0]),
            // Both branches of a switched expression must agree, exactly as for `+`.
            Node::Select(_, a, b) => DimNode::Add(*a, *b),
            // Boolean nodes are never operands of real nodes.
            Node::Bool(_) | Node::Compare(..) | Node::And(..) | Node::Or(..) | Node::Not(_) => {
                DimNode::Number(1.0)
            }
        }
    }
}

fn function(op: UnaryOp) -> Function {
    match op {
        UnaryOp::Exp => Function::Exp,
        UnaryOp::Ln => Function::Log,
        UnaryOp::Log10 => Function::Log10,
        UnaryOp::Sqrt => Function::Sqrt,
        UnaryOp::Abs => Function::Abs,
        UnaryOp::Sgn | UnaryOp::Neg => Function::Sgn,
        UnaryOp::Sin | UnaryOp::Asin => Function::Sin,
        UnaryOp::Cos | UnaryOp::Acos => Function::Cos,
        UnaryOp::Tan | UnaryOp::Atan => Function::Tan,
        UnaryOp::Tanh | UnaryOp::Sinh | UnaryOp::Cosh => Function::Tanh,
    }
}

/// Which variables and parameters have an invalid unit string.
struct Invalid {
    vars: Vec<bool>,
    params: Vec<bool>,
}

impl Invalid {
    /// Whether the expression `id` reads a quantity with an invalid unit.
    fn used_in(&self, arena: &ExprArena, id: ExprId) -> bool {
        if !self.vars.iter().chain(&self.params).any(|&b| b) {
            return false;
        }
        arena.leaves(&[id]).iter().any(|l| match l {
            Leaf::Var(v) | Leaf::Der(v) => self.vars[v.0 as usize],
            Leaf::Param(p) => self.params[p.0 as usize],
            Leaf::Time => false,
        })
    }
}

/// Parses unit strings once each; a bad string is diagnosed at the first declaration using it.
struct UnitTable {
    cache: HashMap<String, Option<Dimension>>,
    diags: Vec<Diagnostic>,
}

impl UnitTable {
    /// Whether `unit` was parsed and rejected.
    fn is_invalid(&self, unit: Option<&String>) -> bool {
        unit.is_some_and(|u| matches!(self.cache.get(u), Some(None)))
    }

    fn dimension(&mut self, unit: Option<&String>, span: Span) -> Dimension {
        let Some(text) = unit else {
            return Dimension::DIMENSIONLESS;
        };
        if let Some(d) = self.cache.get(text) {
            return d.unwrap_or(Dimension::DIMENSIONLESS);
        }
        let parsed = match Unit::parse(text) {
            Ok(u) => Some(u.dimension),
            Err(e) => {
                self.diags.push(
                    Diagnostic::error(BAD_UNIT, span, format!("invalid unit \"{text}\": {e}"))
                        .with_label("declared with this unit"),
                );
                None
            }
        };
        self.cache.insert(text.clone(), parsed);
        parsed.unwrap_or(Dimension::DIMENSIONLESS)
    }
}

/// Checks the dimensions of `flat`; returns the diagnostics (errors, or warnings with
/// `UnitCheck := "warn"`).
pub fn check_units(flat: &mut FlatModel) -> Vec<Diagnostic> {
    let mode = flat
        .procedure
        .solution_parameters
        .iter()
        .find_map(|p| match (&p.value, p.key) {
            (SolutionValue::Text(t), "UnitCheck") => Some(t.to_lowercase()),
            _ => None,
        });
    if mode.as_deref() == Some("off") {
        return Vec::new();
    }
    let mut table = UnitTable {
        cache: HashMap::new(),
        diags: Vec::new(),
    };
    let var_dims: Vec<Dimension> = flat
        .vars
        .iter()
        .map(|v| table.dimension(v.unit.as_ref(), v.span))
        .collect();
    let der_dims: Vec<Dimension> = var_dims
        .iter()
        .map(|d| d.checked_div(&Dimension::TIME).unwrap_or(*d))
        .collect();
    let param_dims: Vec<Dimension> = flat
        .params
        .iter()
        .map(|p| table.dimension(p.unit.as_ref(), p.span))
        .collect();
    let param_values: Vec<f64> = flat.params.iter().map(|p| p.value).collect();
    // Quantities whose unit string is invalid (`E130`) have no dimension: equations and values
    // that use them are not checked, so the bad string is reported once, not as mismatches.
    let invalid = Invalid {
        vars: flat
            .vars
            .iter()
            .map(|v| table.is_invalid(v.unit.as_ref()))
            .collect(),
        params: flat
            .params
            .iter()
            .map(|p| table.is_invalid(p.unit.as_ref()))
            .collect(),
    };
    let (exponents, pairs) = side_tables(&mut flat.arena);
    let mut diags = table.diags;
    let view = View {
        arena: &flat.arena,
        var_dims: &var_dims,
        der_dims: &der_dims,
        param_dims: &param_dims,
        param_values: &param_values,
        exponents: &exponents,
        pairs: &pairs,
        literals_fit: false,
    };
    let initial: &[crate::flat::FlatEq] = match &flat.initial {
        Initial::Equations(eqs) => eqs,
        _ => &[],
    };
    for eq in flat.eqs.iter().chain(initial) {
        if constant_side(&flat.arena, eq.residual) || invalid.used_in(&flat.arena, eq.residual) {
            continue;
        }
        if let Err(e) = crate::units::analysis::infer(&view, eq.residual) {
            diags.push(equation_error(&view, eq.residual, &e, eq.span));
        }
    }
    let reset_view = View {
        literals_fit: true,
        ..view
    };
    if let Some(task) = &flat.procedure.schedule {
        check_resets(&reset_view, task, &var_dims, &invalid, &mut diags);
    }
    for c in &flat.value_checks {
        let (target, bad) = match c.target {
            ValueTarget::Var(v) => (var_dims[v.0 as usize], invalid.vars[v.0 as usize]),
            ValueTarget::Param(p) => (param_dims[p.0 as usize], invalid.params[p.0 as usize]),
        };
        if bad || invalid.used_in(&flat.arena, c.value) {
            continue;
        }
        check_value(
            &reset_view,
            c.value,
            target,
            c.span,
            "in this value",
            &mut diags,
        );
    }
    if mode.as_deref() == Some("warn") {
        for d in &mut diags {
            d.severity = Severity::Warning;
        }
    }
    diags
}

/// `x = 2.5`: a side that is a bare number is a value in the other side's unit (as in SET and
/// ASSIGN), so the equation fits whatever that unit is.
fn constant_side(arena: &ExprArena, residual: ExprId) -> bool {
    match arena.node(residual) {
        Node::Binary(BinaryOp::Sub, a, b) => {
            arena.as_constant(a).is_some() || arena.as_constant(b).is_some()
        }
        _ => false,
    }
}

/// Interns the exponent constants of `PowI` nodes and records MIN/MAX operand pairs.
fn side_tables(arena: &mut ExprArena) -> (HashMap<u32, ExprId>, HashMap<u32, [ExprId; 2]>) {
    let mut powi = Vec::new();
    let mut pairs = HashMap::new();
    for (i, node) in arena.nodes().iter().enumerate() {
        match *node {
            Node::PowI(_, n) => powi.push((i as u32, n)),
            Node::Binary(BinaryOp::Min | BinaryOp::Max, a, b) => {
                pairs.insert(i as u32, [a, b]);
            }
            _ => {}
        }
    }
    let exponents = powi
        .into_iter()
        .map(|(i, n)| (i, arena.constant(f64::from(n))))
        .collect();
    (exponents, pairs)
}

fn equation_error(
    view: &View<'_>,
    residual: ExprId,
    e: &DimensionError<ExprId>,
    span: Span,
) -> Diagnostic {
    let mut hint = None;
    let message = match e {
        DimensionError::Mismatch {
            at, left, right, ..
        } if *at == residual
            && matches!(view.arena.node(residual), Node::Binary(BinaryOp::Sub, ..)) =>
        {
            hint = dimensionless_hint(left, right);
            format!("unit mismatch: the left side is {left}, the right side is {right}")
        }
        other => format!("unit mismatch: {other}"),
    };
    let d = Diagnostic::error(UNIT_MISMATCH, span, message).with_label("in this equation");
    match hint {
        Some(h) => d.with_hint(h),
        None => d,
    }
}

/// When one side of an equation is dimensionless and the other is not (a signal, such as the
/// stdlib PI's `PV`, `SP` and `u`, set to a physical quantity): how to scale it.
fn dimensionless_hint(left: &Dimension, right: &Dimension) -> Option<String> {
    let unit = match (left.is_dimensionless(), right.is_dimensionless()) {
        (true, false) => right,
        (false, true) => left,
        _ => return None,
    };
    Some(format!(
        "one side is dimensionless: scale the other by a parameter carrying its unit, e.g. \
         `PARAMETER ref AS REAL DEFAULT 1.0 UNIT = \"{unit}\"` and `x / ref` (or declare the \
         dimensionless variable with a UNIT)"
    ))
}

fn check_resets(
    view: &View<'_>,
    task: &FlatTask,
    var_dims: &[Dimension],
    invalid: &Invalid,
    diags: &mut Vec<Diagnostic>,
) {
    match task {
        FlatTask::Sequence(tasks) => {
            for t in tasks {
                check_resets(view, t, var_dims, invalid, diags);
            }
        }
        FlatTask::Reset(specs, _) => {
            for s in specs {
                let ResetTarget::Var(v) = s.target else {
                    continue;
                };
                if invalid.vars[v.0 as usize] || invalid.used_in(view.arena, s.value) {
                    continue;
                }
                let target = var_dims[v.0 as usize];
                check_value(view, s.value, target, s.span, "in this RESET", diags);
            }
        }
        _ => {}
    }
}

/// A value given in the target's unit: it must have the target's dimension unless it is a bare
/// number.
fn check_value(
    view: &View<'_>,
    value: ExprId,
    target: Dimension,
    span: Span,
    label: &str,
    diags: &mut Vec<Diagnostic>,
) {
    if view.arena.as_constant(value).is_some() {
        return;
    }
    match crate::units::analysis::infer(view, value) {
        Ok(inferred) => {
            if let Some(d) = inferred.dimension()
                && d != target
            {
                diags.push(
                    Diagnostic::error(
                        UNIT_MISMATCH,
                        span,
                        format!("unit mismatch: the target is {target}, the value is {d}"),
                    )
                    .with_label(label),
                );
            }
        }
        Err(e) => diags.push(
            Diagnostic::error(UNIT_MISMATCH, span, format!("unit mismatch: {e}")).with_label(label),
        ),
    }
}
