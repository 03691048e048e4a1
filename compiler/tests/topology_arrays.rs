//! TOPOLOGY over unit arrays: a FOR loop of connections (`T(i).Out -> T(i+1).In`) and a
//! connection between whole arrays (`A.Out -> B.In`, element by element, nested arrays too) give
//! the same flat model as the connections written out by hand — same variables, and every
//! equation with the same residual at random points (to 1e-12) — and the mistakes have clear
//! diagnostics: sides of different sizes (`E108`), an index out of range (`E114`, reported once,
//! not for every loop value), a port connected twice through an array (`E119`).

use gmpc_compiler::expr::Leaf;
use gmpc_compiler::flat::FlatModel;
use gmpc_compiler::flatten::flatten;
use gmpc_compiler::{Library, compile};
use gmpc_lang::Diagnostic;

const TANK: &str = r#"
TYPE
  Len = 1.0 : -1E9 : 1E9 UNIT = "m"
  MassFlow = 1.0 : -1E9 : 1E9 UNIT = "kg/s"
  Conc = 0.5 : -1E9 : 1E9 UNIT = "1"
END
PORT_TYPE Material
  F AS MassFlow
  c AS Conc
END
MODEL Tank
  PARAMETER
    A AS REAL DEFAULT 2.0 UNIT = "kg/m"
    k AS REAL DEFAULT 0.5 UNIT = "kg/(m*s)"
  VARIABLE
    h AS Len
  PORT
    In AS INLET Material
    Out AS OUTLET Material
  EQUATION
    A * $h = In.F - Out.F ;
    Out.F = k * h ;
    Out.c = 0.9 * In.c ;
END
MODEL Train
  PARAMETER N AS INTEGER DEFAULT 4
  UNIT T AS ARRAY(N) OF Tank
END
"#;

/// The shared models, `plant` (a MODEL Plant) and a PROCESS instantiating it as `F`.
fn source(plant: &str) -> String {
    format!("{TANK}\n{plant}\nPROCESS P\n  UNIT F AS Plant\nEND\n")
}

fn flat(text: &str) -> FlatModel {
    flatten(&Library::single("t.gpm", text), None).unwrap_or_else(|d| panic!("{d:#?}"))
}

fn errors(text: &str) -> Vec<Diagnostic> {
    match flatten(&Library::single("t.gpm", text), None) {
        Ok(_) => panic!("expected errors"),
        Err(d) => d.into_iter().filter(Diagnostic::is_error).collect(),
    }
}

/// Random values in [-2, 2) (splitmix64), one per variable and one per derivative.
fn random_point(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
    };
    let vars = (0..n).map(|_| next()).collect();
    let ders = (0..n).map(|_| next()).collect();
    (vars, ders)
}

fn residuals(model: &FlatModel, vars: &[f64], ders: &[f64]) -> Vec<f64> {
    model
        .eqs
        .iter()
        .map(|e| {
            model.arena.eval_f64(e.residual, &mut |leaf| match leaf {
                Leaf::Var(v) => vars[v.0 as usize],
                Leaf::Der(v) => ders[v.0 as usize],
                Leaf::Param(p) => model.params[p.0 as usize].value,
                Leaf::Time => 0.0,
            })
        })
        .collect()
}

/// `generated` and `by_hand` (two MODEL Plant bodies) flatten to the same variables and to
/// equations with the same residuals, equation by equation, at random points.
fn assert_same_model(generated: &str, by_hand: &str) {
    let a = flat(&source(generated));
    let b = flat(&source(by_hand));
    let names = |m: &FlatModel| m.vars.iter().map(|v| v.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b), "the variables differ");
    assert_eq!(a.eqs.len(), b.eqs.len(), "the numbers of equations differ");
    let connections = |m: &FlatModel| {
        m.eqs
            .iter()
            .filter(|e| e.origin == gmpc_compiler::flat::EqOrigin::Connection)
            .count()
    };
    assert!(connections(&a) > 0, "no connection equations");
    assert_eq!(connections(&a), connections(&b));
    for seed in 1..=10 {
        let (vars, ders) = random_point(a.vars.len(), seed);
        let (ra, rb) = (residuals(&a, &vars, &ders), residuals(&b, &vars, &ders));
        for (i, (x, y)) in ra.iter().zip(&rb).enumerate() {
            assert!(
                (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                "seed {seed}, equation {i}: {x} vs {y}"
            );
        }
        // The connections are not trivially satisfied at a random point.
        assert!(ra.iter().all(|r| r.is_finite()) && ra.iter().any(|r| r.abs() > 1e-3));
    }
}

#[test]
fn a_tank_train_connected_in_a_for_loop_equals_the_train_written_out() {
    assert_same_model(
        "MODEL Plant
  UNIT T AS ARRAY(4) OF Tank
  TOPOLOGY
    FOR i := 1 TO 3 DO
      T(i).Out -> T(i + 1).In ;
    END
END",
        "MODEL Plant
  UNIT T AS ARRAY(4) OF Tank
  TOPOLOGY
    T(1).Out -> T(2).In ;
    T(2).Out -> T(3).In ;
    T(3).Out -> T(4).In ;
END",
    );
    // A STEP, a size from a parameter, and a loop inside a sub-model.
    assert_same_model(
        "MODEL Plant
  PARAMETER N AS INTEGER DEFAULT 5
  UNIT T AS ARRAY(N) OF Tank
  TOPOLOGY
    FOR i := N TO 2 STEP -2 DO T(i - 1).Out -> T(i).In ; END
END",
        "MODEL Plant
  PARAMETER N AS INTEGER DEFAULT 5
  UNIT T AS ARRAY(N) OF Tank
  TOPOLOGY
    T(4).Out -> T(5).In ;
    T(2).Out -> T(3).In ;
END",
    );
}

#[test]
fn whole_unit_arrays_connect_element_by_element() {
    assert_same_model(
        "MODEL Plant
  UNIT A AS ARRAY(3) OF Tank
    B AS ARRAY(3) OF Tank
  TOPOLOGY
    A.Out -> B.In ;
END",
        "MODEL Plant
  UNIT A AS ARRAY(3) OF Tank
    B AS ARRAY(3) OF Tank
  TOPOLOGY
    A(1).Out -> B(1).In ;
    A(2).Out -> B(2).In ;
    A(3).Out -> B(3).In ;
END",
    );
    // Nested arrays fan out row-major (trains x tanks); an indexed train is one row.
    assert_same_model(
        "MODEL Plant
  UNIT C AS ARRAY(2) OF Train
    D AS ARRAY(2) OF Train
    E AS ARRAY(4) OF Tank
  TOPOLOGY
    C.T.Out -> D.T.In ;
    D(2).T.Out -> E.In ;
END",
        "MODEL Plant
  UNIT C AS ARRAY(2) OF Train
    D AS ARRAY(2) OF Train
    E AS ARRAY(4) OF Tank
  TOPOLOGY
    FOR j := 1 TO 2 DO
      FOR i := 1 TO 4 DO C(j).T(i).Out -> D(j).T(i).In ; END
    END
    D(2).T(1).Out -> E(1).In ; D(2).T(2).Out -> E(2).In ;
    D(2).T(3).Out -> E(3).In ; D(2).T(4).Out -> E(4).In ;
END",
    );
}

#[test]
fn a_train_built_in_a_loop_compiles_with_its_inlet_assigned() {
    let text = format!(
        "{TANK}
MODEL Plant
  PARAMETER N AS INTEGER DEFAULT 6
  UNIT T AS ARRAY(N) OF Tank
  TOPOLOGY
    FOR i := 1 TO N - 1 DO T(i).Out -> T(i + 1).In ; END
END
PROCESS P
  UNIT F AS Plant
  ASSIGN
    F.T(1).In.F := 1.0 ;
    F.T(1).In.c := 0.8 ;
  INITIAL STEADY_STATE
END
"
    );
    let model = flat(&text);
    // 6 tanks x (h, In.F, In.c, Out.F, Out.c) = 30 unknowns; 18 model + 10 connection
    // equations + 2 ASSIGNed inputs.
    assert_eq!(model.vars.len(), 30);
    assert_eq!(model.eqs.len(), 28);
    compile(&Library::single("t.gpm", text.as_str()), None).unwrap_or_else(|d| panic!("{d:#?}"));
}

/// The text a diagnostic points at.
fn spanned<'t>(text: &'t str, d: &Diagnostic) -> &'t str {
    &text[d.primary.span.start as usize..d.primary.span.end as usize]
}

#[test]
fn sides_of_different_sizes_are_e108_naming_both_sizes() {
    let text = source(
        "MODEL Plant
  UNIT A AS ARRAY(3) OF Tank
    B AS ARRAY(4) OF Tank
  TOPOLOGY
    A.Out -> B.In ;
END",
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(found[0].code.0, "E108");
    assert_eq!(
        found[0].message,
        "`A.Out` names 3 ports but `B.In` names 4 ports"
    );
    assert_eq!(spanned(&text, &found[0]), "A.Out -> B.In ;");
    assert!(
        found[0]
            .hint
            .as_deref()
            .is_some_and(|h| h.contains("FOR loop")),
        "{found:#?}"
    );

    let text = source(
        "MODEL Plant
  UNIT A AS ARRAY(3) OF Tank
    S AS Tank
  TOPOLOGY
    A.Out -> S.In ;
END",
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(found[0].code.0, "E108");
    assert_eq!(
        found[0].message,
        "`A.Out` names 3 ports but `S.In` names one port"
    );
    assert!(
        found[0]
            .hint
            .as_deref()
            .is_some_and(|h| h.contains("Mixer") && h.contains("T(1).Out")),
        "{found:#?}"
    );
}

#[test]
fn an_index_out_of_range_in_a_loop_is_e114_once_with_the_value() {
    let text = source(
        "MODEL Plant
  UNIT T AS ARRAY(4) OF Tank
  TOPOLOGY
    FOR i := 1 TO 4 DO T(i).Out -> T(i + 1).In ; END
END",
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(found[0].code.0, "E114");
    assert_eq!(found[0].message, "index 5 is out of range 1..4 of `T`");
    assert_eq!(spanned(&text, &found[0]), "i + 1");
}

#[test]
fn a_port_connected_twice_through_an_array_names_the_element() {
    let text = source(
        "MODEL Plant
  UNIT A AS ARRAY(3) OF Tank
    B AS ARRAY(3) OF Tank
    X AS Tank
  TOPOLOGY
    A.Out -> B.In ;
    A(2).Out -> X.In ;
END",
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(found[0].code.0, "E119");
    assert_eq!(found[0].message, "port `A(2).Out` is connected twice");
    assert_eq!(spanned(&text, &found[0]), "A(2).Out");

    // The other way round, the array connection names the element it repeats.
    let text = source(
        "MODEL Plant
  UNIT A AS ARRAY(3) OF Tank
    B AS ARRAY(3) OF Tank
    X AS Tank
  TOPOLOGY
    X.Out -> B(3).In ;
    A.Out -> B.In ;
END",
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(found[0].message, "port `F.B(3).In` is connected twice");
}

#[test]
fn a_port_member_or_a_direction_error_in_an_array_connection_is_reported_once() {
    let text = source(
        "MODEL Plant
  UNIT A AS ARRAY(3) OF Tank
    B AS ARRAY(3) OF Tank
  TOPOLOGY
    A.In -> B.In ;
    A.Out.F -> B(1).In ;
END",
    );
    let found = errors(&text);
    assert_eq!(found.len(), 2, "{found:#?}");
    assert_eq!(found[0].code.0, "E117");
    assert_eq!(
        found[0].message,
        "`F.A(1).In` is connected against its direction"
    );
    assert_eq!(found[1].code.0, "E105");
    assert_eq!(found[1].message, "`A.Out.F` is not a port");
}
