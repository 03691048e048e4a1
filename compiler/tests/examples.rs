//! The two examples of the language reference compile, with the counts stated there
//! (CSTR: 9 variables, 5 equations, 4 DOF; flowsheet: 32 variables, 27 equations, 5 DOF).

use gmpc_compiler::dae::VarKind;
use gmpc_compiler::expr::Leaf;
use gmpc_compiler::{CompiledProcess, Library, compile, emit};

fn example(name: &str) -> (Library, CompiledProcess) {
    let path = format!("{}/../examples/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("example exists");
    let lib = Library::single(name, text);
    let compiled = match compile(&lib, None) {
        Ok(c) => c,
        Err(d) => panic!("{name} does not compile: {d:#?}"),
    };
    (lib, compiled)
}

fn names(c: &CompiledProcess, kind: VarKind) -> Vec<String> {
    (0..c.dae.vars.len())
        .filter(|&i| c.dae.kinds[i] == kind)
        .map(|i| c.dae.vars[i].name.clone())
        .collect()
}

#[test]
fn cstr_counts() {
    let (lib, c) = example("cstr.gpm");
    println!("{}", emit::dae(&c.dae, lib.sources()));
    assert_eq!(c.dae.vars.len(), 9);
    assert_eq!(c.dae.equations.len(), 5);
    assert_eq!(c.dae.degrees_of_freedom(), 4);
    assert_eq!(names(&c, VarKind::State), ["R1.Ca", "R1.T"]);
    assert_eq!(names(&c, VarKind::Algebraic), ["R1.k", "R1.r", "R1.Q"]);
    let inputs: Vec<&str> = c
        .dae
        .inputs
        .iter()
        .map(|&u| c.dae.var(u).name.as_str())
        .collect();
    assert_eq!(inputs, ["R1.F", "R1.Caf", "R1.Tf", "R1.Tc"]);
    assert_eq!(c.dae.input_values, [0.1, 1.0, 350.0, 300.0]);
    assert_eq!(c.dae.params.len(), 6);
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
}

#[test]
fn flowsheet_counts() {
    let (lib, c) = example("flowsheet.gpm");
    println!("{}", emit::dae(&c.dae, lib.sources()));
    assert_eq!(c.dae.vars.len(), 32);
    assert_eq!(c.dae.equations.len(), 27);
    assert_eq!(c.dae.degrees_of_freedom(), 5);
    assert_eq!(c.dae.inputs.len(), 5);
    assert_eq!(
        names(&c, VarKind::State),
        [
            "P.R101.N",
            "P.R101.NA",
            "P.R101.T",
            "P.V201.ML",
            "P.V201.NA"
        ]
    );
    assert_eq!(c.dae.algebraics.len(), 32 - 5 - 5);
}

/// The high-index pendulum (index 3) is reduced to index 1: the length constraint is
/// differentiated twice, the velocity equations once, two dummy derivatives become algebraic,
/// two states remain, and the reduced system passes the index-1 check.
#[test]
fn pendulum_is_reduced_to_index_one() {
    let path = format!(
        "{}/tests/corpus/invalid/e207_index_reduced_pendulum.gpm",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).expect("corpus file");
    let lib = Library::single("pendulum.gpm", text.clone());
    let c = compile(&lib, None).unwrap_or_else(|d| panic!("{d:#?}"));
    // E207, and E208 for the missing INITIAL section.
    let codes: Vec<&str> = c.warnings.iter().map(|w| w.code.as_str()).collect();
    assert_eq!(codes, ["E208", "E207"], "{:#?}", c.warnings);
    let w = &c.warnings[1];
    assert!(w.message.contains("index-3"), "{}", w.message);
    assert_eq!(&text[w.primary.span.range()], "x^2 + y^2 = L^2 ;");
    // 5 original equations + 2 derivatives of the constraint + 2 of the velocity equations,
    // + 1 link for the second-order state that the dummy selection leaves.
    let dump = emit::dae(&c.dae, lib.sources());
    assert_eq!(c.dae.equations.len(), 10, "{dump}");
    assert_eq!(c.dae.states.len(), 2, "{dump}");
    assert_eq!(c.dae.n_unknowns(), c.dae.equations.len());
    assert!(c.structure.report.is_nonsingular());
    // Every reduced residual is an exact consequence of the pendulum: at a consistent point
    // (angle a, angular velocity w) with the exact derivatives, all residuals vanish.
    let (a, w, l, g) = (0.3f64, 0.7f64, 1.0f64, 9.81f64);
    let (x, y) = (l * a.sin(), -l * a.cos());
    let (u, v) = (l * a.cos() * w, l * a.sin() * w);
    let lambda = (g * a.cos() + l * w * w) / l;
    let (ddx, ddy) = (-lambda * x, -lambda * y - g);
    let value = |name: &str| -> f64 {
        match name {
            "p.x" => x,
            "p.y" => y,
            "p.u" | "der(p.x)" => u,
            "p.v" | "der(p.y)" => v,
            "p.lambda" => lambda,
            "der(p.u)" | "der(der(p.x))" => ddx,
            "der(p.v)" | "der(der(p.y))" => ddy,
            other => panic!("unexpected variable {other}"),
        }
    };
    for eq in &c.dae.equations {
        let r = c.dae.arena.eval_f64(eq.residual, &mut |leaf| match leaf {
            Leaf::Var(id) => value(&c.dae.var(id).name),
            Leaf::Der(id) => value(&format!("der({})", c.dae.var(id).name)),
            Leaf::Param(p) => c.dae.params[p.0 as usize].value,
            Leaf::Time => 0.0,
        });
        assert!(r.abs() < 1e-12, "residual {r} at {:?}\n{dump}", eq.span);
    }
}

/// Inline snapshots of the structural dumps of the CSTR (`gmpc compile --emit incidence|blt`).
#[test]
fn cstr_incidence_and_blt_dumps() {
    let (_, c) = example("cstr.gpm");
    let incidence = emit::incidence(&c.dae, &c.structure);
    assert_eq!(
        incidence,
        "incidence 5 equations x 5 unknowns, 9 entries
unknowns
  u0 $R1.Ca
  u1 $R1.T
  u2 R1.k
  u3 R1.r
  u4 R1.Q
rows
  e0: *R1.k
  e1: R1.k, *R1.r
  e2: *R1.Q
  e3: *$R1.Ca, R1.r
  e4: *$R1.T, R1.r, R1.Q
"
    );
    assert_eq!(
        emit::blt(&c.dae, &c.structure),
        "blt 5 blocks, largest 1
  b0 [1]: e0 -> R1.k
  b1 [1]: e1 -> R1.r
  b2 [1]: e2 -> R1.Q
  b3 [1]: e3 -> $R1.Ca
  b4 [1]: e4 -> $R1.T
"
    );
}

/// An algebraic loop shows up as one BLT block holding all its equations.
#[test]
fn an_algebraic_loop_is_one_blt_block() {
    let text = r#"
TYPE
  Num = 1.0 : -1E9 : 1E9
END
MODEL Loop
  VARIABLE a, b, c, d AS Num
  EQUATION
    a = 1 ;
    b + c = a ;
    b - c * c = 0.5 ;
    d = b * c ;
END
PROCESS P
  UNIT l AS Loop
END
"#;
    let lib = Library::single("loop.gpm", text);
    let c = compile(&lib, None).unwrap_or_else(|d| panic!("{d:#?}"));
    assert_eq!(
        emit::blt(&c.dae, &c.structure),
        "blt 3 blocks, largest 2
  b0 [1]: e0 -> l.a
  b1 [2]: e1 e2 -> l.b, l.c
  b2 [1]: e3 -> l.d
"
    );
}
