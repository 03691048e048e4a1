//! SIGMA and PRODUCT over the units of a unit array (`SIGMA(T.q)`): the flat residual equals the
//! hand-written sum over `T(1).q, T(2).q, …` at random points (member arrays, nested and 2-D unit
//! arrays, `$`, parameters), the unit check of such sums, and the diagnostics (with spans and
//! hints) of what stays unsupported: a unit array without an index outside a reduction, a unit
//! array used as a value, ragged shapes.

use gmpc_compiler::expr::Leaf;
use gmpc_compiler::flat::FlatModel;
use gmpc_compiler::flatten::{check_units, flatten};
use gmpc_compiler::{Library, compile};
use gmpc_lang::Diagnostic;

const TYPES: &str = r#"
TYPE
  Len = 1.0 : -1E9 : 1E9 UNIT = "m"
  Speed = 0.0 : -1E9 : 1E9 UNIT = "m/s"
  Val = 0.0 : -1E9 : 1E9 UNIT = "1"
END
MODEL Tank
  PARAMETER
    k AS REAL DEFAULT 1.5 UNIT = "1/s"
    L AS REAL DEFAULT 2.0 UNIT = "m"
  VARIABLE
    h AS Len
    q AS Speed
    x AS ARRAY(2) OF Val
  EQUATION
    $h = k * L - q ;
    q = k * h ;
    x(1) = h / L ; x(2) = 3 ;
END
"#;

/// A file of the shared TYPEs and Tank, `plant` (a MODEL Plant) and a PROCESS instantiating it.
fn source(plant: &str) -> String {
    format!("{TYPES}\n{plant}\nPROCESS P\n  UNIT F AS Plant\nEND\n")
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

/// The residual of the equation that starts with `start` in `text`, evaluated at `point`.
fn residual_of(model: &FlatModel, text: &str, start: &str, point: &Point) -> f64 {
    let pos = text
        .find(start)
        .unwrap_or_else(|| panic!("`{start}` not in the source"));
    let eqs: Vec<_> = model
        .eqs
        .iter()
        .filter(|e| e.span.start as usize == pos)
        .collect();
    assert_eq!(eqs.len(), 1, "one scalar equation at `{start}`");
    model
        .arena
        .eval_f64(eqs[0].residual, &mut |leaf| match leaf {
            Leaf::Var(v) => point.vars[v.0 as usize],
            Leaf::Der(v) => point.ders[v.0 as usize],
            Leaf::Param(p) => model.params[p.0 as usize].value,
            Leaf::Time => 0.0,
        })
}

/// Values of every variable and derivative, random in [-2, 2) (splitmix64).
struct Point {
    vars: Vec<f64>,
    ders: Vec<f64>,
}

fn random_point(model: &FlatModel, seed: u64) -> Point {
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
    };
    let n = model.vars.len();
    let vars = (0..n).map(|_| next()).collect();
    let ders = (0..n).map(|_| next()).collect();
    Point { vars, ders }
}

/// `reduced = <expr>` and `manual = <hand-written>` have the same residual when `reduced` and
/// `manual` take the same value.
fn assert_same_residual(text: &str, reduced: &str, manual: &str) {
    let model = flat(text);
    let a = model
        .var_by_name(&format!("F.{}", reduced.split(' ').next().expect("name")))
        .expect("reduced variable");
    let b = model
        .var_by_name(&format!("F.{}", manual.split(' ').next().expect("name")))
        .expect("manual variable");
    for seed in 1..=20 {
        let mut point = random_point(&model, seed);
        point.vars[b.0 as usize] = point.vars[a.0 as usize];
        let r1 = residual_of(&model, text, reduced, &point);
        let r2 = residual_of(&model, text, manual, &point);
        assert!(
            (r1 - r2).abs() <= 1e-12 * (1.0 + r2.abs()),
            "seed {seed}: {r1} vs {r2}"
        );
    }
}

#[test]
fn sigma_over_a_unit_array_is_the_sum_over_its_units() {
    let text = source(
        "MODEL Plant
  UNIT T AS ARRAY(3) OF Tank
  VARIABLE total AS Speed
    manual AS Speed
  EQUATION
    total = SIGMA(T.q) ;
    manual = T(1).q + T(2).q + T(3).q ;
END",
    );
    assert_same_residual(&text, "total = SIGMA", "manual = T(1)");
}

#[test]
fn product_derivatives_parameters_and_element_wise_terms_over_units() {
    let text = source(
        "MODEL Plant
  UNIT T AS ARRAY(3) OF Tank
  VARIABLE a AS Val
    b AS Val
    c AS Speed
    d AS Speed
    e AS Val
    f AS Val
  EQUATION
    a = PRODUCT(T.h / T.L) ;
    b = T(1).h / T(1).L * (T(2).h / T(2).L) * (T(3).h / T(3).L) ;
    c = SIGMA($T.h) + SIGMA(T.k * T.h) ;
    d = $T(1).h + $T(2).h + $T(3).h + (T(1).k * T(1).h + T(2).k * T(2).h + T(3).k * T(3).h) ;
    e = SIGMA(T.x(1) * 2) ;
    f = T(1).x(1) * 2 + T(2).x(1) * 2 + T(3).x(1) * 2 ;
END",
    );
    assert_same_residual(&text, "a = PRODUCT", "b = T(1)");
    assert_same_residual(&text, "c = SIGMA", "d = $T(1)");
    assert_same_residual(&text, "e = SIGMA", "f = T(1)");
}

#[test]
fn a_member_array_is_reduced_over_units_and_elements() {
    // SIGMA(T.x) has shape [3, 2] (units x elements) and sums all six, as SIGMA of a 2-D
    // variable array does; SIGMA(T.x(2)) sums one element over the units.
    let text = source(
        "MODEL Plant
  UNIT T AS ARRAY(3) OF Tank
  VARIABLE all AS Val
    all_manual AS Val
    second AS Val
    second_manual AS Val
  EQUATION
    all = SIGMA(T.x) ;
    all_manual = T(1).x(1) + T(1).x(2) + T(2).x(1) + T(2).x(2) + T(3).x(1) + T(3).x(2) ;
    second = SIGMA(T.x(2)) ;
    second_manual = T(1).x(2) + T(2).x(2) + T(3).x(2) ;
END",
    );
    assert_same_residual(&text, "all = SIGMA", "all_manual = T(1)");
    assert_same_residual(&text, "second = SIGMA", "second_manual = T(1)");
}

#[test]
fn nested_and_two_dimensional_unit_arrays() {
    let text = format!(
        "{TYPES}
MODEL Column
  UNIT Tr AS ARRAY(2) OF Tank
END
MODEL Plant
  UNIT C AS ARRAY(2) OF Column
    G AS ARRAY(2, 2) OF Tank
  VARIABLE n AS Speed
    n_manual AS Speed
    one AS Speed
    one_manual AS Speed
    g AS Len
    g_manual AS Len
  EQUATION
    n = SIGMA(C.Tr.q) ;
    n_manual = C(1).Tr(1).q + C(1).Tr(2).q + C(2).Tr(1).q + C(2).Tr(2).q ;
    one = SIGMA(C(2).Tr.q) ;
    one_manual = C(2).Tr(1).q + C(2).Tr(2).q ;
    g = SIGMA(G.h) ;
    g_manual = G(1, 1).h + G(1, 2).h + G(2, 1).h + G(2, 2).h ;
END
PROCESS P
  UNIT F AS Plant
END
"
    );
    assert_same_residual(&text, "n = SIGMA", "n_manual = C(1)");
    assert_same_residual(&text, "one = SIGMA", "one_manual = C(2)");
    assert_same_residual(&text, "g = SIGMA", "g_manual = G(1, 1)");
}

#[test]
fn a_sigma_over_units_is_unit_checked() {
    let good = source(
        "MODEL Plant
  UNIT T AS ARRAY(3) OF Tank
  VARIABLE total AS Speed
  EQUATION total = SIGMA(T.q) + SIGMA(T.k * T.h) ;
END",
    );
    let mut model = flat(&good);
    let found = check_units(&mut model);
    assert!(found.iter().all(|d| !d.is_error()), "{found:#?}");

    // m/s + m: the sum mixes units (E131 at the equation, as for any SIGMA).
    let bad = source(
        "MODEL Plant
  UNIT T AS ARRAY(3) OF Tank
  VARIABLE total AS Speed
  EQUATION total = SIGMA(T.q + T.h) ;
END",
    );
    let mut model = flat(&bad);
    let found: Vec<Diagnostic> = check_units(&mut model)
        .into_iter()
        .filter(Diagnostic::is_error)
        .collect();
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(found[0].code.0, "E131");
    let at = spanned(&bad, &found[0]);
    assert_eq!(at, "total = SIGMA(T.q + T.h) ;");
    // The whole pipeline refuses it too.
    assert!(compile(&Library::single("t.gpm", bad.as_str()), None).is_err());
}

/// The text a diagnostic points at.
fn spanned<'t>(text: &'t str, d: &Diagnostic) -> &'t str {
    &text[d.primary.span.start as usize..d.primary.span.end as usize]
}

#[test]
fn a_unit_array_without_an_index_outside_a_reduction_is_e114_with_a_hint() {
    let text = source(
        "MODEL Plant
  UNIT T AS ARRAY(3) OF Tank
  VARIABLE total AS Speed
  EQUATION total = T.q ;
END",
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    let d = &found[0];
    assert_eq!(d.code.0, "E114");
    assert_eq!(d.message, "unit array `T` needs an index");
    assert_eq!(spanned(&text, d), "T");
    assert_eq!(
        d.hint.as_deref(),
        Some(
            "index one unit, e.g. `T(1).q`, or reduce over all units: `SIGMA(T.q)` or `PRODUCT(T.q)`"
        )
    );
}

#[test]
fn the_e114_hint_keeps_the_other_indices_of_the_path() {
    let text = format!(
        "{TYPES}
MODEL Column
  UNIT Tr AS ARRAY(2, 2) OF Tank
END
MODEL Plant
  UNIT C AS ARRAY(2) OF Column
  VARIABLE v AS Val
  EQUATION v = C(1).Tr.x(2) ;
END
PROCESS P
  UNIT F AS Plant
END
"
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(spanned(&text, &found[0]), "Tr");
    let hint = found[0].hint.as_deref().expect("hint");
    assert!(hint.contains("`C(1).Tr(1, 1).x(2)`"), "{hint}");
    assert!(hint.contains("`SIGMA(C(1).Tr.x(2))`"), "{hint}");
}

#[test]
fn a_unit_array_as_the_value_of_a_reduction_is_an_error() {
    let text = source(
        "MODEL Plant
  UNIT T AS ARRAY(3) OF Tank
  VARIABLE total AS Speed
  EQUATION total = SIGMA(T) ;
END",
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    assert_eq!(found[0].code.0, "E105");
    assert_eq!(spanned(&text, &found[0]), "T");
    assert!(
        found[0]
            .hint
            .as_deref()
            .expect("hint")
            .contains("SIGMA(T.x)")
    );
}

#[test]
fn ragged_unit_arrays_are_e108_with_a_hint() {
    // The columns have trays arrays of different lengths (an INTEGER parameter SET per column).
    let text = format!(
        "{TYPES}
MODEL Column
  PARAMETER N AS INTEGER DEFAULT 2
  UNIT Tr AS ARRAY(N) OF Tank
END
MODEL Plant
  UNIT C AS ARRAY(2) OF Column
  SET C(2).N := 3 ;
  VARIABLE n AS Speed
  EQUATION n = SIGMA(C.Tr.q) ;
END
PROCESS P
  UNIT F AS Plant
END
"
    );
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:#?}");
    let d = &found[0];
    assert_eq!(d.code.0, "E108");
    assert_eq!(spanned(&text, d), "C.Tr.q");
    assert_eq!(
        d.message,
        "`C.Tr.q` has shape [2] in `C(1)` but [3] in `C(2)`"
    );
    assert_eq!(
        d.hint.as_deref(),
        Some(
            "unit arrays of different lengths are not reduced together; reduce unit by unit, e.g. `SIGMA(C(1).Tr.q) + SIGMA(C(2).Tr.q)`"
        )
    );
}

#[test]
fn unit_arrays_of_different_lengths_combined_element_wise_are_e108() {
    let text = source(
        "MODEL Plant
  UNIT A AS ARRAY(3) OF Tank
    B AS ARRAY(2) OF Tank
  VARIABLE total AS Speed
  EQUATION total = SIGMA(A.q * B.k * B.h) ;
END",
    );
    let found = errors(&text);
    assert!(!found.is_empty());
    assert!(found.iter().all(|d| d.code.0 == "E108"), "{found:#?}");
}

#[test]
fn port_members_are_reduced_over_units() {
    let text = format!(
        "{TYPES}
PORT_TYPE Pipe
  F AS Speed
END
MODEL Source
  PORT Out AS OUTLET Pipe
  EQUATION Out.F = 1 ;
END
MODEL Plant
  UNIT S AS ARRAY(3) OF Source
  VARIABLE out AS Speed
    out_manual AS Speed
  EQUATION
    out = SIGMA(S.Out.F) ;
    out_manual = S(1).Out.F + S(2).Out.F + S(3).Out.F ;
END
PROCESS P
  UNIT F AS Plant
END
"
    );
    assert_same_residual(&text, "out = SIGMA", "out_manual = S(1)");
}
