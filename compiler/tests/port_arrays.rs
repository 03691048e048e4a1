//! Arrays of ports (`In AS ARRAY(N) OF INLET Stream`): a mixer with N inlets written with a port
//! array, `SIGMA(In.F)` and FOR loops over `In(i)`, connected element by element in a loop or
//! as a whole array (`S.Out -> M.In`), gives the same flat model as a mixer with N scalar ports
//! written out by hand — same variables in the same order, every equation with the same
//! residual at random points (to 1e-12) — its residuals vanish at the analytic mass balance, and
//! the misuses have clear diagnostics: an inlet left open (`E127`, naming the elements), an
//! index on a single port or none on a port array (`E114`), sides of different sizes (`E108`),
//! an index out of range (`E114` with the value), a port connected twice (`E119`).

use gmpc_compiler::expr::Leaf;
use gmpc_compiler::flat::{EqOrigin, FlatModel};
use gmpc_compiler::flatten::flatten;
use gmpc_compiler::{Library, compile};
use gmpc_lang::Diagnostic;

const COMMON: &str = r#"
TYPE
  MassFlow = 1.0 : -1E9 : 1E9 UNIT = "kg/s"
  Conc = 0.5 : -1E9 : 1E9 UNIT = "1"
END
PORT_TYPE Stream
  F AS MassFlow
  c AS ARRAY(2) OF Conc
END
MODEL Source
  PORT Out AS OUTLET Stream
END
"#;

/// The mixer with a port array of `N` inlets.
const MIXER: &str = r#"
MODEL Mixer
  PARAMETER N AS INTEGER DEFAULT 3
  PORT
    In AS ARRAY(N) OF INLET Stream
    Out AS OUTLET Stream
  EQUATION
    Out.F = SIGMA(In.F) ;
    FOR j := 1 TO 2 DO
      Out.F * Out.c(j) = SIGMA(In.F * In.c(j)) ;
    END
END
"#;

/// The same mixer for three inlets, written out with scalar ports.
const MIXER_BY_HAND: &str = r#"
MODEL Mixer
  PORT
    In_1, In_2, In_3 AS INLET Stream
    Out AS OUTLET Stream
  EQUATION
    Out.F = In_1.F + In_2.F + In_3.F ;
    FOR j := 1 TO 2 DO
      Out.F * Out.c(j) = In_1.F * In_1.c(j) + In_2.F * In_2.c(j) + In_3.F * In_3.c(j) ;
    END
END
"#;

fn source(mixer: &str, plant: &str, process: &str) -> String {
    format!("{COMMON}\n{mixer}\n{plant}\nPROCESS P\n  UNIT F AS Plant\n{process}\nEND\n")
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

/// Random values in [0.5, 2.5) (splitmix64), one per variable.
fn random_point(n: usize, seed: u64) -> Vec<f64> {
    let mut state = seed;
    (0..n)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 + 0.5
        })
        .collect()
}

fn residuals(model: &FlatModel, vars: &[f64]) -> Vec<f64> {
    model
        .eqs
        .iter()
        .map(|e| {
            model.arena.eval_f64(e.residual, &mut |leaf| match leaf {
                Leaf::Var(v) => vars[v.0 as usize],
                Leaf::Der(_) | Leaf::Time => 0.0,
                Leaf::Param(p) => model.params[p.0 as usize].value,
            })
        })
        .collect()
}

fn names(m: &FlatModel) -> Vec<String> {
    m.vars.iter().map(|v| v.name.clone()).collect()
}

/// `a` and `b` have equations with the same residuals, equation by equation, at random points
/// (their variables correspond by position).
fn assert_same_residuals(a: &FlatModel, b: &FlatModel) {
    assert_eq!(
        a.vars.len(),
        b.vars.len(),
        "the numbers of variables differ"
    );
    assert_eq!(a.eqs.len(), b.eqs.len(), "the numbers of equations differ");
    let connections = |m: &FlatModel| {
        m.eqs
            .iter()
            .filter(|e| e.origin == EqOrigin::Connection)
            .count()
    };
    assert!(connections(a) > 0, "no connection equations");
    assert_eq!(connections(a), connections(b));
    for seed in 1..=10 {
        let vars = random_point(a.vars.len(), seed);
        let (ra, rb) = (residuals(a, &vars), residuals(b, &vars));
        for (i, (x, y)) in ra.iter().zip(&rb).enumerate() {
            assert!(
                (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                "seed {seed}, equation {i}: {x} vs {y}"
            );
        }
        assert!(ra.iter().any(|r| r.abs() > 1e-3), "trivially satisfied");
    }
}

const PLANT_LOOP: &str = "MODEL Plant
  UNIT S AS ARRAY(3) OF Source
  UNIT M AS Mixer
  TOPOLOGY
    FOR i := 1 TO 3 DO S(i).Out -> M.In(i) ; END
END";

#[test]
fn a_mixer_with_a_port_array_equals_the_mixer_written_out_with_scalar_ports() {
    let by_hand = flat(&source(
        MIXER_BY_HAND,
        "MODEL Plant
  UNIT S AS ARRAY(3) OF Source
  UNIT M AS Mixer
  TOPOLOGY
    S(1).Out -> M.In_1 ; S(2).Out -> M.In_2 ; S(3).Out -> M.In_3 ;
END",
        "",
    ));
    let in_a_loop = flat(&source(MIXER, PLANT_LOOP, ""));
    let whole = flat(&source(
        MIXER,
        "MODEL Plant
  UNIT S AS ARRAY(3) OF Source
  UNIT M AS Mixer
  TOPOLOGY
    S.Out -> M.In ;
END",
        "",
    ));
    // The elements' members are variables named as written: `M.In(2).c(1)`.
    let expected: Vec<String> = names(&by_hand)
        .iter()
        .map(|n| {
            n.replace("In_1", "In(1)")
                .replace("In_2", "In(2)")
                .replace("In_3", "In(3)")
        })
        .collect();
    assert_eq!(names(&in_a_loop), expected);
    assert!(names(&in_a_loop).contains(&"F.M.In(2).c(1)".to_owned()));
    assert_eq!(names(&whole), expected);
    assert_same_residuals(&in_a_loop, &by_hand);
    assert_same_residuals(&whole, &by_hand);
    // 3 sources x 3 members, the mixer 3 x 3 + 3; 3 mixer equations, 9 connection equations.
    assert_eq!((in_a_loop.vars.len(), in_a_loop.eqs.len()), (21, 12));
}

#[test]
fn the_residuals_vanish_at_the_analytic_mass_balance() {
    let model = flat(&source(MIXER, PLANT_LOOP, ""));
    let flows = [1.5, 0.25, 3.0];
    let conc = [[0.1, 0.9], [0.6, 0.4], [0.3, 0.7]];
    let total: f64 = flows.iter().sum();
    let mut vars = vec![f64::NAN; model.vars.len()];
    let mut set = |name: &str, value: f64| {
        let v = model
            .var_by_name(name)
            .unwrap_or_else(|| panic!("no variable {name}"));
        vars[v.0 as usize] = value;
    };
    for i in 0..3 {
        for port in [format!("F.S({}).Out", i + 1), format!("F.M.In({})", i + 1)] {
            set(&format!("{port}.F"), flows[i]);
            set(&format!("{port}.c(1)"), conc[i][0]);
            set(&format!("{port}.c(2)"), conc[i][1]);
        }
    }
    set("F.M.Out.F", total);
    for (j, name) in ["F.M.Out.c(1)", "F.M.Out.c(2)"].into_iter().enumerate() {
        let mixed = flows.iter().zip(&conc).map(|(f, c)| f * c[j]).sum::<f64>() / total;
        set(name, mixed);
    }
    assert!(vars.iter().all(|v| v.is_finite()), "a variable was not set");
    for (i, r) in residuals(&model, &vars).iter().enumerate() {
        assert!(r.abs() <= 1e-12, "equation {i}: residual {r}");
    }
    // A wrong mixed concentration is seen by the component balance.
    let j = model.var_by_name("F.M.Out.c(2)").expect("c(2)").0 as usize;
    vars[j] += 1e-3;
    assert!(residuals(&model, &vars).iter().any(|r| r.abs() > 1e-4));
}

#[test]
fn a_process_with_its_sources_assigned_compiles() {
    let text = source(
        MIXER,
        PLANT_LOOP,
        "  ASSIGN
    WITHIN F DO
      S(1).Out.F := 1 ; S(2).Out.F := 2 ; S(3).Out.F := 3 ;
      S(1).Out.c(1) := 0.1 ; S(2).Out.c(1) := 0.2 ; S(3).Out.c(1) := 0.3 ;
      S(1).Out.c(2) := 0.9 ; S(2).Out.c(2) := 0.8 ; S(3).Out.c(2) := 0.7 ;
    END",
    );
    compile(&Library::single("t.gpm", text), None).unwrap_or_else(|d| panic!("{d:#?}"));
}

fn spanned<'t>(text: &'t str, d: &Diagnostic) -> &'t str {
    &text[d.primary.span.start as usize..d.primary.span.end as usize]
}

/// The rendered errors: code, the text they point at, message, label, hint.
fn rendered(text: &str) -> String {
    errors(text)
        .iter()
        .map(|d| {
            format!(
                "{} at `{}`: {}\n  label: {}\n  hint: {}",
                d.code.0,
                spanned(text, d),
                d.message,
                Some(d.primary.message.as_str())
                    .filter(|m| !m.is_empty())
                    .unwrap_or("-"),
                d.hint.as_deref().unwrap_or("-")
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn an_inlet_left_open_is_e127_naming_the_elements_unless_assigned() {
    let short = "MODEL Plant
  UNIT S AS ARRAY(3) OF Source
  UNIT M AS Mixer
  SET M.N := 5 ;
  TOPOLOGY
    FOR i := 1 TO 3 DO S(i).Out -> M.In(i + 1) ; END
END";
    insta::assert_snapshot!(rendered(&source(MIXER, short, "")), @r"
    E127 at `In`: 2 of 5 inlets of `F.M.In` not connected: F.M.In(1), F.M.In(5)
      label: an inlet of this port array is neither connected nor ASSIGNed
      hint: connect it in the TOPOLOGY that uses the unit (e.g. `… .Out -> M.In(1) ;`), ASSIGN its members in the PROCESS (a feed), or give the array fewer elements
    ");
    // A member ASSIGNed, an open inlet is a feed: only the other one is reported.
    let text = source(MIXER, short, "  ASSIGN F.M.In(1).F := 1 ;");
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert!(
        found[0]
            .message
            .contains("1 of 5 inlets of `F.M.In` not connected: F.M.In(5)")
    );
    // An OUTLET array may stay open (its values are computed).
    let splitter = "MODEL Splitter
  PORT In AS INLET Stream
  PORT Out AS ARRAY(2) OF OUTLET Stream
  EQUATION
    FOR i := 1 TO 2 DO Out(i).F = In.F / 2 ; Out(i).c = In.c ; END
END
MODEL Plant
  UNIT S AS Source
  UNIT D AS Splitter
  TOPOLOGY S.Out -> D.In ;
END";
    flat(&source("", splitter, ""));
}

#[test]
fn misused_port_arrays_have_clear_diagnostics() {
    let plant = "MODEL Plant
  UNIT S AS ARRAY(2) OF Source
  UNIT M AS Mixer
  VARIABLE y AS MassFlow
  EQUATION
    y = M.In.F ;
    y = M.Out(1).F + S(1).Out.F(2) ;
  TOPOLOGY
    S.Out -> M.In ;
END";
    insta::assert_snapshot!(rendered(&source(MIXER, plant, "")), @r"
    E114 at `In`: port array `In` needs an index
      label: `In` is an array of 3 ports
      hint: index one port, e.g. `M.In(1).F`, or reduce over all ports: `SIGMA(M.In.F)` or `PRODUCT(M.In.F)`
    E114 at `Out(1)`: port `Out` is not an array and takes no index
      label: an index on a single port
      hint: write `Out.<member>`, or declare an array of ports: `Out AS ARRAY(N) OF OUTLET <PortType>`
    E114 at `F(2)`: `F` has 0 dimensions but 1 index is given
      label: -
      hint: -
    E108 at `S.Out -> M.In ;`: `S.Out` names 2 ports but `M.In` names 3 ports
      label: a connection over unit or port arrays joins the ports element by element
      hint: connect the matching parts in a FOR loop, e.g. `FOR i := 1 TO 3 DO A(i).Out -> B(i + 1).In ; END`
    ");
    let plant = "MODEL Plant
  UNIT S AS ARRAY(3) OF Source
  UNIT M AS Mixer
  TOPOLOGY
    FOR i := 1 TO 3 DO S(i).Out -> M.In(i + 1) ; END
    S(1).Out -> M.In ;
END";
    insta::assert_snapshot!(rendered(&source(MIXER, plant, "")), @r"
    E114 at `i + 1`: index 4 is out of range 1..3 of `In`
      label: `i + 1` is 4 when i = 3
      hint: the FOR loop runs past the array: valid indices are 1..3; adjust its bounds (e.g. `TO N - 1` for an index `i + 1`) or the index
    E108 at `S(1).Out -> M.In ;`: `S(1).Out` names one port but `M.In` names 3 ports
      label: a connection over unit or port arrays joins the ports element by element
      hint: a connection joins one OUTLET to one INLET: index one unit or port (e.g. `T(1).Out`, `M.In(1)`), or use a Mixer or Splitter model to join or split streams
    ");
    let plant = "MODEL Plant
  UNIT S AS ARRAY(3) OF Source
  UNIT M AS Mixer
  TOPOLOGY
    S.Out -> M.In ;
    S(2).Out -> M.In(3) ;
END";
    insta::assert_snapshot!(rendered(&source(MIXER, plant, "")), @r"
    E119 at `S(2).Out`: port `S(2).Out` is connected twice
      label: one OUTLET connects to one INLET
      hint: use a Mixer or Splitter model to branch streams
    ");
}

#[test]
fn nested_arrays_fan_out_over_units_then_ports() {
    // Two mixers of three inlets each, fed by a 2 x 3 array of sources, in one connection.
    let plant = "MODEL Bank
  UNIT S AS ARRAY(3) OF Source
END
MODEL Plant
  UNIT B AS ARRAY(2) OF Bank
  UNIT M AS ARRAY(2) OF Mixer
  VARIABLE total AS MassFlow
  EQUATION
    total = SIGMA(M.In.F) ;
  TOPOLOGY
    B.S.Out -> M.In ;
END";
    let whole = flat(&source(MIXER, plant, ""));
    let by_loop = flat(&source(
        MIXER,
        &plant
            .replace("SIGMA(M.In.F)", "SIGMA(M(1).In.F) + SIGMA(M(2).In.F)")
            .replace(
                "B.S.Out -> M.In ;",
                "FOR a := 1 TO 2 DO FOR b := 1 TO 3 DO B(a).S(b).Out -> M(a).In(b) ; END END",
            ),
        "",
    ));
    assert_eq!(names(&whole), names(&by_loop));
    assert_same_residuals(&whole, &by_loop);
}

/// The stdlib Mixer (`stdlib/units.gpm`, a port array of `N` GasStream inlets) fed by a unit
/// array of three feeds in one whole-array connection.
const STDLIB_PLANT: &str = r#"
USE "stdlib/units.gpm" ;
MODEL Feed EXTENDS ComponentData
  PORT Out AS OUTLET GasStream
END
MODEL Plant
  UNIT
    S AS ARRAY(3) OF Feed
    M AS Mixer
  SET M.N := 3 ;
  TOPOLOGY
    S.Out -> M.In ;
END
"#;

/// The same flowsheet with the mixer written out for three scalar inlets.
const STDLIB_PLANT_BY_HAND: &str = r#"
USE "stdlib/units.gpm" ;
MODEL Feed EXTENDS ComponentData
  PORT Out AS OUTLET GasStream
END
MODEL Mixer3 EXTENDS ComponentData
  PORT
    In_1, In_2, In_3 AS INLET GasStream
    Out AS OUTLET GasStream
  EQUATION
    Out.F = In_1.F + In_2.F + In_3.F ;
    FOR i := 1 TO NC DO
      Out.F * Out.z(i) = In_1.F * In_1.z(i) + In_2.F * In_2.z(i) + In_3.F * In_3.z(i) ;
    END
    Out.F * Out.h = In_1.F * In_1.h + In_2.F * In_2.h + In_3.F * In_3.h ;
    Out.P = In_1.P ;
    In_2.P = In_1.P ;
    In_3.P = In_1.P ;
END
MODEL Plant
  UNIT
    S AS ARRAY(3) OF Feed
    M AS Mixer3
  TOPOLOGY
    S(1).Out -> M.In_1 ; S(2).Out -> M.In_2 ; S(3).Out -> M.In_3 ;
END
"#;

fn stdlib_flat(plant: &str, process: &str) -> FlatModel {
    let text = format!("{plant}\nPROCESS P\n  UNIT F AS Plant\n{process}\nEND\n");
    flatten(&Library::single("t.gpm", text), None).unwrap_or_else(|d| panic!("{d:#?}"))
}

#[test]
fn the_stdlib_mixer_equals_a_mixer_written_out_and_closes_the_mass_balance() {
    let mixer = stdlib_flat(STDLIB_PLANT, "");
    let by_hand = stdlib_flat(STDLIB_PLANT_BY_HAND, "");
    let expected: Vec<String> = names(&by_hand)
        .iter()
        .map(|n| {
            (1..=3).fold(n.clone(), |n, k| {
                n.replace(&format!("In_{k}"), &format!("In({k})"))
            })
        })
        .collect();
    assert_eq!(names(&mixer), expected);
    assert_same_residuals(&mixer, &by_hand);

    // Three feeds of 8 components: the outlet of the analytic balances.
    let flows = [10.0, 25.0, 5.0];
    let enthalpy = [-1200.0, -800.0, 300.0];
    let mut z = [[0.0; 8]; 3];
    for (k, zk) in z.iter_mut().enumerate() {
        for (i, zi) in zk.iter_mut().enumerate() {
            *zi = 1.0 + ((i * 7 + k * 3) % 5) as f64;
        }
        let sum: f64 = zk.iter().sum();
        zk.iter_mut().for_each(|zi| *zi /= sum);
    }
    let total: f64 = flows.iter().sum();
    let mut vars = vec![f64::NAN; mixer.vars.len()];
    let mut set = |name: String, value: f64| {
        let v = mixer
            .var_by_name(&name)
            .unwrap_or_else(|| panic!("no variable {name}"));
        vars[v.0 as usize] = value;
    };
    for k in 0..3 {
        for port in [format!("F.S({}).Out", k + 1), format!("F.M.In({})", k + 1)] {
            set(format!("{port}.F"), flows[k]);
            set(format!("{port}.h"), enthalpy[k]);
            set(format!("{port}.P"), 68.0);
            for (i, zi) in z[k].iter().enumerate() {
                set(format!("{port}.z({})", i + 1), *zi);
            }
        }
    }
    set("F.M.Out.F".into(), total);
    set("F.M.Out.P".into(), 68.0);
    let h_out = (0..3).map(|k| flows[k] * enthalpy[k]).sum::<f64>() / total;
    set("F.M.Out.h".into(), h_out);
    let mut z_out_sum = 0.0;
    for i in 0..8 {
        let zi = flows.iter().zip(&z).map(|(f, zk)| f * zk[i]).sum::<f64>() / total;
        z_out_sum += zi;
        set(format!("F.M.Out.z({})", i + 1), zi);
    }
    assert!(
        (z_out_sum - 1.0).abs() < 1e-14,
        "the mixed composition sums to {z_out_sum}"
    );
    assert!(vars.iter().all(|v| v.is_finite()), "a variable was not set");
    // Residuals are flows times enthalpies (~1e4): zero to 1e-12 relative.
    for (i, r) in residuals(&mixer, &vars).iter().enumerate() {
        assert!(r.abs() <= 1e-12 * 4e4, "equation {i}: residual {r}");
    }
    let j = mixer.var_by_name("F.M.Out.z(3)").expect("z(3)").0 as usize;
    vars[j] *= 1.001;
    assert!(residuals(&mixer, &vars).iter().any(|r| r.abs() > 1e-4));
}

#[test]
fn the_stdlib_mixer_with_its_feeds_assigned_compiles_to_a_square_model() {
    let mut assign = String::from("  ASSIGN\n    WITHIN F DO\n      S(1).Out.P := 68 ;\n");
    for k in 1..=3 {
        assign.push_str(&format!(
            "      S({k}).Out.F := {k} ; S({k}).Out.h := -1000 ;\n"
        ));
        for i in 1..=8 {
            assign.push_str(&format!("      S({k}).Out.z({i}) := 0.125 ;\n"));
        }
    }
    assign.push_str("    END\n");
    let text = format!("{STDLIB_PLANT}\nPROCESS P\n  UNIT F AS Plant\n{assign}END\n");
    compile(&Library::single("t.gpm", text.clone()), None).unwrap_or_else(|d| panic!("{d:#?}"));
    // The third feed left unconnected: the mixer's third inlet is open (E127).
    let open = text.replace(
        "S.Out -> M.In ;",
        "S(1).Out -> M.In(1) ; S(2).Out -> M.In(2) ;",
    );
    let found = errors(&open);
    assert!(
        found
            .iter()
            .any(|d| d.code.0 == "E127" && d.message.contains("F.M.In(3)")),
        "{found:#?}"
    );
}

#[test]
fn port_arrays_of_different_lengths_in_a_unit_array_are_e108() {
    // Two mixers of 3 and 2 inlets: `S.Out -> M.In` over both cannot be rectangular.
    let plant = "MODEL Bank
  UNIT S AS ARRAY(3) OF Source
END
MODEL Plant
  UNIT B AS ARRAY(2) OF Bank
  UNIT M AS ARRAY(2) OF Mixer
  SET M(2).N := 2 ;
  TOPOLOGY
    B.S.Out -> M.In ;
END";
    let text = source(MIXER, plant, "");
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(found[0].code.0, "E108");
    assert_eq!(spanned(&text, &found[0]), "In");
    assert!(
        found[0]
            .message
            .contains("port array `In` has shape [3] in one unit and [2] in another"),
        "{}",
        found[0].message
    );
    // The same reduction is E108 too, naming both units.
    let plant = plant.replace(
        "  TOPOLOGY\n    B.S.Out -> M.In ;",
        "  VARIABLE y AS MassFlow\n  EQUATION\n    y = SIGMA(M.In.F) ;",
    );
    let found = errors(&source(MIXER, &plant, ""));
    assert!(
        found
            .iter()
            .any(|d| d.code.0 == "E108" && d.message.contains("`M(2)`")),
        "{found:#?}"
    );
}
