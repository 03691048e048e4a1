//! The documentation block shared by the generated headers of both controllers (CDAL and the
//! condensed active set): model, sample time, dimensions, move blocking, the interface and the
//! signals with their units, linearisation point and bounds. Each header adds its own title
//! line before it and its solver paragraph after it.

use super::ControllerSpec;
use super::emit::{comment_text, double};
use std::fmt::Write;

fn label(names: &[String], prefix: &str, i: usize) -> String {
    names
        .get(i)
        .map_or_else(|| format!("{prefix}{i}"), |s| comment_text(s))
}

fn unit(units: &[String], i: usize) -> String {
    units
        .get(i)
        .map_or_else(String::new, |u| format!(" [{}]", comment_text(u)))
}

pub(super) fn lin(v: &[f64], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(0.0)
}

fn bound_text(lo: f64, hi: f64) -> String {
    format!("[{}, {}]", double(lo), double(hi))
}

/// Appends the shared documentation to `h`. `how_solved` continues the interface paragraph
/// after the QP (how it is solved and what is returned), ending with `" *\n"`.
pub(super) fn problem_doc(h: &mut String, spec: &ControllerSpec, how_solved: &str) {
    let p = &spec.problem;
    let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
    let n = &spec.name;
    if !spec.source.is_empty() {
        let _ = writeln!(h, " * Model: {}", comment_text(&spec.source));
    }
    if let Some(ts) = spec.sample_time {
        let _ = writeln!(
            h,
            " * Sample time: {} s (call {n}_mpc_step once per sample).",
            double(ts)
        );
    }
    let _ = writeln!(
        h,
        " * Dimensions: NX = {nx} states, NU = {nu} inputs, NY = {ny} outputs, horizon NH = {}.",
        p.horizon
    );
    if p.is_blocked() {
        let _ = writeln!(
            h,
            " * Move blocking: control horizon NC = {} (the moves du_NC..du_(NH-1) are held at 0).",
            p.free_moves()
        );
    }
    h.push_str(
        " *\n * Interface: ABSOLUTE values in and out. The step subtracts the linearisation point\n\
         \x20* (x - x_lin, u_prev - u_lin, r - y_lin), solves the deviation-variable MPC QP\n\
         \x20*   min 1/2 sum_t |y_{t+1} - r|^2_Wy + |du_t|^2_Wdu  s.t. the linear model and the bounds\n",
    );
    h.push_str(how_solved);
    h.push_str(" * States (x, linearisation point x_lin):\n");
    for i in 0..nx {
        let _ = writeln!(
            h,
            " *   x[{i}] {}{} lin {}",
            label(&spec.state_names, "x", i),
            unit(&spec.state_units, i),
            double(lin(&spec.x_lin, i))
        );
    }
    h.push_str(" * Inputs (u, u_prev; u_lin; deviation bounds on u - u_lin and on the move du):\n");
    for j in 0..nu {
        let _ = writeln!(
            h,
            " *   u[{j}] {}{} lin {} u-u_lin in {} du in {}",
            label(&spec.input_names, "u", j),
            unit(&spec.input_units, j),
            double(lin(&spec.u_lin, j)),
            bound_text(p.u_min[j], p.u_max[j]),
            bound_text(p.du_min[j], p.du_max[j])
        );
    }
    h.push_str(" * Outputs (r = setpoints; y_lin; deviation bounds on y - y_lin):\n");
    for k in 0..ny {
        let soft = p
            .soft
            .as_ref()
            .filter(|s| s.is_soft(k))
            .map_or_else(String::new, |s| {
                format!(
                    " soft (l1 {}, quadratic {})",
                    double(s.l1[k]),
                    double(s.quadratic[k])
                )
            });
        let _ = writeln!(
            h,
            " *   r[{k}] {}{} lin {} y-y_lin in {}{soft}",
            label(&spec.output_names, "y", k),
            unit(&spec.output_units, k),
            double(lin(&spec.y_lin, k)),
            bound_text(p.y_min[k], p.y_max[k]),
        );
    }
}
