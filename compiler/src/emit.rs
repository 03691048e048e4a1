//! Stable text dumps of the compiler stages, for `gmpc compile --emit flat|dae|incidence|blt` and
//! snapshot tests. Everything is printed in id order (which is source/instantiation order), so the
//! output only changes when the model does. Source positions are `line:column` of the file.

use crate::dae::{Analysis, DaeSystem, Unknown, VarKind};
use crate::expr::{ExprArena, ExprId, Leaf};
use crate::flat::{FlatEq, FlatModel, FlatParam, FlatVar, Initial};
use gmpc_lang::{SourceMap, Span};
use std::fmt::Write as _;

/// Which dump to produce.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Flat variables, parameters and equations.
    Flat,
    /// Classified DAE.
    Dae,
    /// Equation × unknown incidence.
    Incidence,
    /// Block lower-triangular order.
    Blt,
}

impl Stage {
    /// Parses `flat`, `dae`, `incidence` or `blt`.
    pub fn from_name(name: &str) -> Option<Stage> {
        match name {
            "flat" => Some(Stage::Flat),
            "dae" => Some(Stage::Dae),
            "incidence" => Some(Stage::Incidence),
            "blt" => Some(Stage::Blt),
            _ => None,
        }
    }
}

fn position(sources: &SourceMap, span: Span) -> String {
    let files = sources.files();
    match files.get(span.file.0 as usize) {
        Some(f) => {
            let (line, col) = f.line_index.line_col(&f.text, span.start);
            format!("{line}:{col}")
        }
        None => "?".to_string(),
    }
}

fn expr(arena: &ExprArena, e: ExprId, vars: &[FlatVar], params: &[FlatParam]) -> String {
    arena
        .display(e, |leaf, f| match leaf {
            Leaf::Var(v) => f.write_str(&vars[v.0 as usize].name),
            Leaf::Der(v) => write!(f, "${}", vars[v.0 as usize].name),
            Leaf::Param(p) => f.write_str(&params[p.0 as usize].name),
            Leaf::Time => f.write_str("TIME"),
        })
        .to_string()
}

fn unit(u: &Option<String>) -> String {
    u.as_ref().map(|u| format!(" \"{u}\"")).unwrap_or_default()
}

fn write_params(out: &mut String, params: &[FlatParam]) {
    let _ = writeln!(out, "parameters ({})", params.len());
    for p in params {
        let _ = writeln!(out, "  {} = {}{}", p.name, p.value, unit(&p.unit));
    }
}

fn write_var(out: &mut String, v: &FlatVar, tag: &str) {
    let _ = writeln!(
        out,
        "  {}{} : {} = {} [{}, {}]{}",
        tag,
        v.name,
        v.type_name,
        v.default,
        v.lower,
        v.upper,
        unit(&v.unit)
    );
}

fn write_eqs(
    out: &mut String,
    title: &str,
    eqs: &[FlatEq],
    arena: &ExprArena,
    vars: &[FlatVar],
    params: &[FlatParam],
    sources: &SourceMap,
) {
    let _ = writeln!(out, "{title} ({})", eqs.len());
    for (i, e) in eqs.iter().enumerate() {
        let _ = writeln!(
            out,
            "  e{i} @{}: {} = 0",
            position(sources, e.span),
            expr(arena, e.residual, vars, params)
        );
    }
}

fn write_initial(
    out: &mut String,
    initial: &Initial,
    arena: &ExprArena,
    vars: &[FlatVar],
    params: &[FlatParam],
    sources: &SourceMap,
) {
    match initial {
        Initial::None => {
            let _ = writeln!(out, "initial: none");
        }
        Initial::SteadyState { .. } => {
            let _ = writeln!(out, "initial: steady state");
        }
        Initial::Equations(eqs) => write_eqs(out, "initial", eqs, arena, vars, params, sources),
    }
}

/// The flat model: parameters, variables, equations, ASSIGN, PRESET, INITIAL.
pub fn flat(model: &FlatModel, sources: &SourceMap) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "process {}", model.name);
    write_params(&mut out, &model.params);
    let _ = writeln!(out, "variables ({})", model.vars.len());
    for v in &model.vars {
        write_var(&mut out, v, "");
    }
    let (a, v, p) = (&model.arena, &model.vars, &model.params);
    write_eqs(&mut out, "equations", &model.eqs, a, v, p, sources);
    let _ = writeln!(out, "assigned ({})", model.assigned.len());
    for s in &model.assigned {
        let _ = writeln!(out, "  {} := {}", v[s.var.0 as usize].name, s.value);
    }
    let _ = writeln!(out, "preset ({})", model.presets.len());
    for s in &model.presets {
        let _ = writeln!(out, "  {} := {}", v[s.var.0 as usize].name, s.value);
    }
    write_initial(&mut out, &model.initial, a, v, p, sources);
    out
}

/// The DAE: counts, the partition (x, z, u with values), parameters, residuals, INITIAL.
pub fn dae(dae: &DaeSystem, sources: &SourceMap) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "dae {}", dae.name);
    let _ = writeln!(
        out,
        "counts: variables {}, equations {}, states {}, algebraic {}, inputs {}, parameters {}, \
         degrees of freedom {}",
        dae.vars.len(),
        dae.equations.len(),
        dae.states.len(),
        dae.algebraics.len(),
        dae.inputs.len(),
        dae.params.len(),
        dae.degrees_of_freedom()
    );
    for (title, kind) in [
        ("states x", VarKind::State),
        ("algebraic z", VarKind::Algebraic),
    ] {
        let ids: Vec<_> = (0..dae.vars.len())
            .filter(|&i| dae.kinds[i] == kind)
            .collect();
        let _ = writeln!(out, "{title} ({})", ids.len());
        for i in ids {
            write_var(&mut out, &dae.vars[i], "");
        }
    }
    let _ = writeln!(out, "inputs u ({})", dae.inputs.len());
    for (u, value) in dae.inputs.iter().zip(&dae.input_values) {
        let _ = writeln!(out, "  {} := {}", dae.var(*u).name, value);
    }
    write_params(&mut out, &dae.params);
    let (a, v, p) = (&dae.arena, &dae.vars, &dae.params);
    write_eqs(&mut out, "residuals F", &dae.equations, a, v, p, sources);
    write_initial(&mut out, &dae.initial, a, v, p, sources);
    out
}

fn unknown_name(dae: &DaeSystem, u: Unknown) -> String {
    match u {
        Unknown::Derivative(v) => format!("${}", dae.var(v).name),
        Unknown::Algebraic(v) => dae.var(v).name.clone(),
    }
}

/// The incidence of each residual in the unknowns `(x', z)`, with the matched unknown marked `*`.
pub fn incidence(dae: &DaeSystem, analysis: &Analysis) -> String {
    let mut out = String::new();
    let g = &analysis.incidence;
    let _ = writeln!(
        out,
        "incidence {} equations x {} unknowns, {} entries",
        g.n_equations(),
        g.n_variables(),
        g.n_edges()
    );
    let _ = writeln!(out, "unknowns");
    for (k, &u) in analysis.unknowns.iter().enumerate() {
        let _ = writeln!(out, "  u{k} {}", unknown_name(dae, u));
    }
    let _ = writeln!(out, "rows");
    for e in g.equations() {
        let matched = analysis.report.matching.var_of(e);
        let cols: Vec<String> = g
            .vars_of(e)
            .iter()
            .map(|&c| {
                let star = if Some(c) == matched { "*" } else { "" };
                format!("{star}{}", unknown_name(dae, analysis.unknown(c)))
            })
            .collect();
        let _ = writeln!(out, "  e{}: {}", e.index(), cols.join(", "));
    }
    out
}

/// The block lower-triangular order: each block's equations and the unknowns they solve for.
pub fn blt(dae: &DaeSystem, analysis: &Analysis) -> String {
    let mut out = String::new();
    let blocks = &analysis.report.blocks;
    let _ = writeln!(
        out,
        "blt {} blocks, largest {}",
        blocks.len(),
        blocks.largest_block()
    );
    for (k, b) in blocks.iter().enumerate() {
        let eqs: Vec<String> = b
            .equations
            .iter()
            .map(|e| format!("e{}", e.index()))
            .collect();
        let unknowns: Vec<String> = b
            .variables
            .iter()
            .map(|&c| unknown_name(dae, analysis.unknown(c)))
            .collect();
        let _ = writeln!(
            out,
            "  b{k} [{}]: {} -> {}",
            b.len(),
            eqs.join(" "),
            unknowns.join(", ")
        );
    }
    out
}
