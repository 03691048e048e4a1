//! Local balance of each MODEL (language item 8): a warning when an instance's subtree holds
//! more equations than variables, since no ASSIGN can repair that. Fewer equations are normal
//! (open INLETs and ASSIGNed variables supply the rest), so they are only reported in dumps.

use super::codes;
use crate::flat::FlatModel;
use gmpc_lang::Diagnostic;

/// Per-instance subtree counts: (variables, equations, inlet members), parents first.
pub(crate) fn subtree_counts(flat: &FlatModel) -> Vec<(usize, usize, usize)> {
    let n = flat.instances.len();
    let mut counts = vec![(0usize, 0usize, 0usize); n];
    for v in &flat.vars {
        counts[v.instance as usize].0 += 1;
    }
    for e in &flat.eqs {
        counts[e.instance as usize].1 += 1;
    }
    for (i, inst) in flat.instances.iter().enumerate() {
        counts[i].2 = inst.inlet_members as usize;
    }
    // Children have larger indices than their parents: accumulate bottom-up.
    for i in (1..n).rev() {
        if let Some(p) = flat.instances[i].parent {
            let (v, e) = (counts[i].0, counts[i].1);
            counts[p as usize].0 += v;
            counts[p as usize].1 += e;
        }
    }
    counts
}

/// `E210` warnings, one per over-determined MODEL (reported at its first instance).
pub(crate) fn model_balance(flat: &FlatModel) -> Vec<Diagnostic> {
    let counts = subtree_counts(flat);
    let mut warned: Vec<&str> = Vec::new();
    let mut out = Vec::new();
    for (i, inst) in flat.instances.iter().enumerate().skip(1) {
        let (vars, eqs, _) = counts[i];
        if eqs > vars && !warned.contains(&inst.model.as_str()) {
            warned.push(&inst.model);
            out.push(
                Diagnostic::warning(
                    codes::MODEL_OVERDETERMINED,
                    inst.span,
                    format!(
                        "model `{}` is over-determined: {} for {}",
                        inst.model,
                        super::count(eqs, "equation", "equations"),
                        super::count(vars, "variable", "variables")
                    ),
                )
                .with_label(format!("instance `{}`", inst.name)),
            );
        }
    }
    out
}
