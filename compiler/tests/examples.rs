//! The two examples of the language reference compile, with the counts stated there
//! (CSTR: 9 variables, 5 equations, 4 DOF; flowsheet: 32 variables, 27 equations, 5 DOF).

use gmpc_compiler::dae::VarKind;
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

/// The high-index pendulum is reported with its index, the constraint and the differentiation
/// counts of every equation involved.
#[test]
fn pendulum_reports_index_three_at_the_constraint() {
    let path = format!(
        "{}/tests/corpus/invalid/e204_high_index_pendulum.gpm",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).expect("corpus file");
    let lib = Library::single("pendulum.gpm", text.clone());
    let errors = compile(&lib, None).expect_err("index 3 is not accepted");
    assert_eq!(errors.len(), 1, "{errors:#?}");
    let d = &errors[0];
    assert_eq!(d.code.as_str(), "E204");
    assert!(d.message.contains("index 3"), "{}", d.message);
    assert!(
        d.message.contains("differentiated 2 time(s)"),
        "{}",
        d.message
    );
    assert_eq!(&text[d.primary.span.range()], "x^2 + y^2 = L^2 ;");
    // The velocity equations are differentiated once; they are named as secondary labels.
    let once: Vec<&str> = d
        .secondary
        .iter()
        .filter(|l| l.message.contains("1 time"))
        .map(|l| &text[l.span.range()])
        .collect();
    assert_eq!(once, ["$x = u ;", "$y = v ;"], "{d:#?}");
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
