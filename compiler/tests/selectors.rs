//! SELECTOR / CASE in the compiler: the switched residuals over the selector input, the
//! transitions, and the structure of every state checked on its own.

use gmpc_compiler::expr::Node;
use gmpc_compiler::{Library, compile};

fn lib(text: &str) -> Library {
    let mut lib = Library::new();
    lib.add("valve.gpm".to_string(), text.to_string());
    lib
}

/// A valve whose `Closed` state is written by `closed` (one equation); the rest is
/// `P2 = 1 + 0.5 * P1 ;` plus `extra`.
fn valve(closed: &str, extra: &str) -> String {
    format!(
        "TYPE
  Num = 1.0 : -1E9 : 1E9
END
MODEL Valve
  PARAMETER
    Cv AS REAL DEFAULT 2
    P1 AS REAL DEFAULT 3
  VARIABLE F, P2, Q AS Num
  SELECTOR
    Pos AS (Open, Closed) DEFAULT Open
  EQUATION
    CASE Pos OF
      WHEN Open :
        F = Cv * (P1 - P2) ;
        SWITCH TO Closed IF TIME > 1 AND P2 < 5 ;
      WHEN Closed :
        {closed}
    END
    Q = 2 * F ;
    {extra}
END
PROCESS P
  UNIT V AS Valve
  INITIALSELECTOR V.Pos := Closed ;
END
"
    )
}

#[test]
fn a_case_is_one_switched_residual_per_equation_over_the_selector_input() {
    let c = compile(&lib(&valve("F = 0 ;", "P2 = 1 + 0.5 * F ;")), None)
        .unwrap_or_else(|d| panic!("{d:#?}"));
    let dae = &c.dae;
    // The selector is an input, ASSIGNed its INITIALSELECTOR state (2 = Closed).
    let pos = dae
        .vars
        .iter()
        .position(|v| v.name == "V.Pos")
        .expect("V.Pos");
    let k = dae
        .inputs
        .iter()
        .position(|u| u.0 as usize == pos)
        .expect("an input");
    assert_eq!(dae.input_values[k], 2.0);
    assert_eq!(dae.selectors.len(), 1);
    assert_eq!(dae.selectors[0].states, ["Open", "Closed"]);
    // Three equations for F, P2, Q: the CASE one is `IF Pos == 1 THEN … ELSE …`.
    assert_eq!(dae.equations.len(), 3);
    assert_eq!(dae.n_unknowns(), 3);
    let switched: Vec<_> = dae
        .equations
        .iter()
        .filter(|e| matches!(dae.arena.node(e.residual), Node::Select(..)))
        .collect();
    assert_eq!(switched.len(), 1);
    let Node::Select(c_id, _, _) = dae.arena.node(switched[0].residual) else {
        unreachable!()
    };
    let text = dae
        .arena
        .display(gmpc_compiler::expr::ExprId(c_id.0), |leaf, f| {
            write!(f, "{leaf:?}")
        });
    assert_eq!(text.to_string(), format!("Var(VarId({pos})) == 1"));
    // One transition, Open (1) → Closed (2), with its compound condition.
    assert_eq!(dae.transitions.len(), 1);
    let t = &dae.transitions[0];
    assert_eq!((t.from, t.to, t.selector.0 as usize), (1.0, 2.0, pos));
    assert!(matches!(dae.arena.cond_node(t.condition), Node::And(..)));
}

#[test]
fn each_state_must_be_structurally_sound_on_its_own() {
    // Closed: `P2 = 2` and `P2 = 1 + 0.5 P1` both fix P2 and nothing fixes F — but the union
    // with Open's `F = Cv (P1 - P2)` matches, so only the per-state check finds it.
    let Err(d) = compile(&lib(&valve("P2 = 2 ;", "P2 = 1 + 0.5 * P1 ;")), None) else {
        panic!("the Closed state is singular");
    };
    let e = d.iter().find(|d| d.is_error()).expect("an error");
    assert!(
        matches!(e.code.as_str(), "E201" | "E202" | "E203"),
        "{e:#?}"
    );
    assert!(
        e.message.starts_with("in state `Closed` of `V.Pos`: "),
        "{}",
        e.message
    );
    // With a sound Closed state the same union compiles.
    compile(&lib(&valve("F = 0 ;", "P2 = 1 + 0.5 * P1 ;")), None)
        .unwrap_or_else(|d| panic!("{d:#?}"));
}

#[test]
fn the_degrees_of_freedom_follow_the_state() {
    // Open couples F and P2 in one 2x2 block; Closed decouples them (F = 0, then P2): both
    // states square with the same unknowns, the selector counted as an input, not a variable
    // to solve for.
    let c = compile(&lib(&valve("F = 0 ;", "P2 = 1 + 0.5 * F ;")), None)
        .unwrap_or_else(|d| panic!("{d:#?}"));
    assert_eq!(c.dae.degrees_of_freedom(), c.dae.inputs.len() as i64);
    // An unequal Closed branch is refused with both counts (E132).
    let Err(d) = compile(&lib(&valve("F = 0 ; Q = 1 ;", "P2 = 1 + 0.5 * F ;")), None) else {
        panic!("unequal branches");
    };
    let e = d.iter().find(|d| d.code.as_str() == "E132").expect("E132");
    assert!(e.message.contains("(Open: 1, Closed: 2)"), "{}", e.message);
}
