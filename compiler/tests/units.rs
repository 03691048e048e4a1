//! Units: unit strings against hand-computed SI dimensions and scales, error messages, printing,
//! and dimensional analysis of equations on a tiny test expression arena.

use gmpc_compiler::units::analysis::{check_equation, infer};
use gmpc_compiler::units::{
    DimNode, Dimension, DimensionError, DimensionalExpr, Function, Inferred, Rational, Unit,
    UnitError,
};
use proptest::prelude::*;

/// Dimension from integer exponents [m, kg, s, A, K, mol, cd].
fn d(exps: [i16; 7]) -> Dimension {
    Dimension::from_integers(exps)
}

fn parse(text: &str) -> Unit {
    Unit::parse(text).unwrap_or_else(|e| panic!("{text:?}: {e}"))
}

fn assert_unit(text: &str, dimension: Dimension, scale: f64) {
    let u = parse(text);
    assert_eq!(
        u.dimension, dimension,
        "{text:?} has dimension {}",
        u.dimension
    );
    assert!(
        (u.scale - scale).abs() <= 1e-12 * scale.abs(),
        "{text:?}: scale {} != {scale}",
        u.scale
    );
    assert_eq!(u.offset, 0.0);
}

const JOULE: [i16; 7] = [2, 1, -2, 0, 0, 0, 0];

#[test]
fn unit_strings_from_the_issue() {
    assert_unit("kg/m^3", d([-3, 1, 0, 0, 0, 0, 0]), 1.0);
    assert_unit("J/(mol*K)", d([2, 1, -2, 0, -1, -1, 0]), 1.0);
    assert_unit("m3/h", d([3, 0, -1, 0, 0, 0, 0]), 1.0 / 3600.0);
    assert_unit("kmol/m^3", d([-3, 0, 0, 0, 0, 1, 0]), 1000.0);
    assert_unit("kmol/m3", d([-3, 0, 0, 0, 0, 1, 0]), 1000.0);
    assert_unit("bar", d([-1, 1, -2, 0, 0, 0, 0]), 1e5);
    assert_unit("1/h", d([0, 0, -1, 0, 0, 0, 0]), 1.0 / 3600.0);
    for dimensionless in ["-", "", "  ", "1"] {
        assert_unit(dimensionless, Dimension::DIMENSIONLESS, 1.0);
    }
}

#[test]
fn unit_strings_from_the_language_examples() {
    assert_unit("m3/min", d([3, 0, -1, 0, 0, 0, 0]), 1.0 / 60.0);
    assert_unit("1/min", d([0, 0, -1, 0, 0, 0, 0]), 1.0 / 60.0);
    assert_unit("kmol/m3/min", d([-3, 0, -1, 0, 0, 1, 0]), 1000.0 / 60.0);
    assert_unit("kJ/min", d([2, 1, -3, 0, 0, 0, 0]), 1000.0 / 60.0);
    assert_unit("kJ/kmol", d([2, 1, -2, 0, 0, -1, 0]), 1.0);
    assert_unit("kJ/m3/K", d([-1, 1, -2, 0, -1, 0, 0]), 1000.0);
    assert_unit("kJ/kmol/K", d([2, 1, -2, 0, -1, -1, 0]), 1.0);
    let half = Rational::new(1, 2).unwrap();
    let mut exps = [Rational::ZERO; 7];
    exps[5] = half;
    exps[2] = Rational::integer(-1);
    assert_unit(
        "kmol^0.5/min",
        Dimension::from_exponents(exps),
        1000f64.sqrt() / 60.0,
    );
    assert_unit(
        "kmol^(1/2)/min",
        Dimension::from_exponents(exps),
        1000f64.sqrt() / 60.0,
    );
}

#[test]
fn prefixes_and_notations() {
    assert_unit("MW", d([2, 1, -3, 0, 0, 0, 0]), 1e6);
    assert_unit("mm", d([1, 0, 0, 0, 0, 0, 0]), 1e-3);
    assert_unit("µm", d([1, 0, 0, 0, 0, 0, 0]), 1e-6);
    assert_unit("um", d([1, 0, 0, 0, 0, 0, 0]), 1e-6);
    assert_unit("cm^3", d([3, 0, 0, 0, 0, 0, 0]), 1e-6);
    assert_unit("mbar", d([-1, 1, -2, 0, 0, 0, 0]), 100.0);
    assert_unit("kg", d([0, 1, 0, 0, 0, 0, 0]), 1.0);
    assert_unit("t/h", d([0, 1, -1, 0, 0, 0, 0]), 1000.0 / 3600.0);
    assert_unit("L/min", d([3, 0, -1, 0, 0, 0, 0]), 1e-3 / 60.0);
    assert_unit("kcal", d(JOULE), 4184.0);
    assert_unit("N.m", d(JOULE), 1.0);
    assert_unit("N·m", d(JOULE), 1.0);
    assert_unit("kg m2 s-2", d(JOULE), 1.0);
    assert_unit("kg*m^2/s^2", d(JOULE), 1.0);
    assert_unit("kg*m**2*s^-2", d(JOULE), 1.0);
    assert_unit("W*h", d(JOULE), 3600.0);
    assert_unit("%", Dimension::DIMENSIONLESS, 0.01);
    assert_unit("1000*mol/m^3", d([-3, 0, 0, 0, 0, 1, 0]), 1000.0);
    assert_unit("1e-3 m", d([1, 0, 0, 0, 0, 0, 0]), 1e-3);
    assert_unit(
        "m^(-1/2)",
        Dimension::LENGTH
            .checked_pow(Rational::new(-1, 2).unwrap())
            .unwrap(),
        1.0,
    );
}

#[test]
fn affine_temperatures_are_explicit() {
    let c = parse("degC");
    assert_eq!(c.dimension, Dimension::TEMPERATURE);
    assert!(c.is_affine());
    assert!((c.to_si(25.0) - 298.15).abs() < 1e-12);
    assert!((c.from_si(273.15)).abs() < 1e-12);
    let f = parse("°F");
    assert!((f.to_si(212.0) - 373.15).abs() < 1e-9);
    assert!((f.to_si(32.0) - 273.15).abs() < 1e-9);
    assert!(parse("(degC)").is_affine());
    for compound in ["J/(kg*degC)", "degC/s", "degC^2", "kJ/kg/°C", "degC2"] {
        assert!(
            matches!(
                Unit::parse(compound),
                Err(UnitError::AffineInCompound { .. })
            ),
            "{compound:?} must be rejected"
        );
    }
    let err = parse("degC").checked_mul(&parse("s")).unwrap_err();
    assert!(matches!(err, UnitError::AffineArithmetic { .. }));
}

#[test]
fn unknown_symbols_suggest_a_spelling() {
    let err = Unit::parse("Kmol/m3").unwrap_err();
    assert_eq!(
        err,
        UnitError::UnknownSymbol {
            symbol: "Kmol".into(),
            at: 0,
            suggestion: Some("kmol".into())
        }
    );
    assert!(err.to_string().contains("did you mean 'kmol'?"), "{err}");
    let err = Unit::parse("kg/mols").unwrap_err();
    assert!(
        matches!(err, UnitError::UnknownSymbol { at: 3, ref suggestion, .. } if suggestion.as_deref() == Some("mol"))
    );
    let err = Unit::parse("furlong").unwrap_err();
    assert!(matches!(err, UnitError::UnknownSymbol { ref suggestion, .. } if suggestion.is_none()));
    assert!(!err.to_string().contains("did you mean"));
}

#[test]
fn malformed_unit_strings_are_errors_not_panics() {
    for bad in [
        "m^",
        "m^x",
        "(m",
        "m)",
        "m/",
        "*m",
        "m^0.3333333",
        "m^(1/0)",
        "0*m",
        "m^(1.5/2)",
    ] {
        let result = Unit::parse(bad);
        assert!(
            matches!(
                result,
                Err(UnitError::Syntax { .. } | UnitError::BadExponent { .. })
            ),
            "{bad:?} gave {result:?}"
        );
    }
    assert_eq!(Unit::parse("km^999"), Err(UnitError::Overflow));
    assert!(matches!(
        Unit::parse("m^99999"),
        Err(UnitError::BadExponent { .. })
    ));
    assert_eq!(
        Unit::parse("m^16000*m^16000*m^16000"),
        Err(UnitError::Overflow)
    );
    let deep = format!("{}m{}", "(".repeat(40), ")".repeat(40));
    assert!(matches!(Unit::parse(&deep), Err(UnitError::Syntax { .. })));
    let fine = format!("{}m{}", "(".repeat(10), ")".repeat(10));
    assert_unit(&fine, Dimension::LENGTH, 1.0);
}

#[test]
fn unit_arithmetic() {
    let j = parse("J");
    let mol_k = parse("mol").checked_mul(&parse("K")).unwrap();
    let per = j.checked_div(&mol_k).unwrap();
    assert!(per.same_dimension(&parse("J/(mol*K)")));
    let km = parse("km").checked_pow(Rational::integer(2)).unwrap();
    assert_eq!(km.dimension, d([2, 0, 0, 0, 0, 0, 0]));
    assert!((km.scale - 1e6).abs() < 1e-6);
    assert!(!parse("kg").same_dimension(&parse("mol")));
}

#[test]
fn printer_uses_si_base_symbols_and_parses_back() {
    assert_eq!(parse("J").dimension.to_string(), "kg*m^2/s^2");
    assert_eq!(parse("J/(mol*K)").dimension.to_string(), "kg*m^2/s^2/K/mol");
    assert_eq!(parse("1/h").dimension.to_string(), "1/s");
    assert_eq!(parse("-").dimension.to_string(), "1");
    assert_eq!(parse("kmol^0.5/min").dimension.to_string(), "mol^(1/2)/s");
    assert_eq!(parse("kmol/m3").to_string(), "1000*mol/m^3");
    for text in [
        "V",
        "ohm",
        "kJ/kmol/K",
        "kmol^0.5/min",
        "m^(-1/3)",
        "kg/m^3",
        "bar",
    ] {
        let u = parse(text);
        let back = parse(&u.to_string());
        assert_eq!(back.dimension, u.dimension, "{text:?} printed as {u}");
        assert!((back.scale - u.scale).abs() <= 1e-12 * u.scale);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn the_parser_never_panics(text in "[kmgsKAJWNPa°Cµ%degol0-9 ^*/.()+\\-]{0,16}") {
        // Any outcome is fine as long as it is a value, and accepted units are linear or a lone
        // affine scale with a finite positive scale.
        if let Ok(unit) = Unit::parse(&text) {
            prop_assert!(unit.scale.is_finite() && unit.scale > 0.0, "{text:?} -> {unit:?}");
        }
    }

    #[test]
    fn any_dimension_round_trips_through_the_printer(
        exps in prop::collection::vec((-6i64..=6, 1i64..=4), 7)
    ) {
        let mut rational = [Rational::ZERO; 7];
        for (slot, &(n, den)) in rational.iter_mut().zip(&exps) {
            *slot = Rational::new(n, den).unwrap();
        }
        let dimension = Dimension::from_exponents(rational);
        let printed = dimension.to_string();
        prop_assert_eq!(parse(&printed).dimension, dimension, "{}", printed);
    }
}

// ---------------------------------------------------------------------------------------------
// Dimensional analysis on a tiny arena.

#[derive(Debug, Clone)]
enum Node {
    Num(f64),
    Q(Dimension, Option<f64>),
    Time,
    Der(u32),
    Neg(u32),
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Pow(u32, u32),
    Call(Function, Vec<u32>),
}

#[derive(Default)]
struct Arena(Vec<Node>);

impl Arena {
    fn push(&mut self, node: Node) -> u32 {
        self.0.push(node);
        (self.0.len() - 1) as u32
    }
    fn q(&mut self, unit: &str) -> u32 {
        self.push(Node::Q(parse(unit).dimension, None))
    }
    fn num(&mut self, v: f64) -> u32 {
        self.push(Node::Num(v))
    }
    fn bin(&mut self, op: fn(u32, u32) -> Node, a: u32, b: u32) -> u32 {
        self.push(op(a, b))
    }
    fn call(&mut self, f: Function, args: &[u32]) -> u32 {
        self.push(Node::Call(f, args.to_vec()))
    }
}

impl DimensionalExpr for Arena {
    type Id = u32;
    fn node(&self, id: u32) -> DimNode<'_, u32> {
        match &self.0[id as usize] {
            Node::Num(v) => DimNode::Number(*v),
            Node::Q(dimension, value) => DimNode::Quantity {
                dimension: *dimension,
                value: *value,
            },
            Node::Time => DimNode::Time,
            Node::Der(a) => DimNode::Derivative(*a),
            Node::Neg(a) => DimNode::Neg(*a),
            Node::Add(a, b) => DimNode::Add(*a, *b),
            Node::Sub(a, b) => DimNode::Sub(*a, *b),
            Node::Mul(a, b) => DimNode::Mul(*a, *b),
            Node::Div(a, b) => DimNode::Div(*a, *b),
            Node::Pow(a, b) => DimNode::Pow(*a, *b),
            Node::Call(f, args) => DimNode::Call(*f, args),
        }
    }
}

fn dim_of(arena: &Arena, id: u32) -> Dimension {
    infer(arena, id).unwrap().dimension().unwrap()
}

#[test]
fn cstr_energy_balance_is_consistent() {
    // rhoCp*V*$T = F*rhoCp*(Tf - T) + (-dH)*V*k0*EXP(-EoR/T)*Ca + UA*(Tc - T)
    let mut a = Arena::default();
    let (rho_cp, v, t) = (a.q("kJ/m3/K"), a.q("m3"), a.q("K"));
    let dt = a.push(Node::Der(t));
    let lhs0 = a.bin(Node::Mul, rho_cp, v);
    let lhs = a.bin(Node::Mul, lhs0, dt);
    let (f, tf) = (a.q("m3/min"), a.q("K"));
    let diff = a.bin(Node::Sub, tf, t);
    let flow0 = a.bin(Node::Mul, f, rho_cp);
    let flow = a.bin(Node::Mul, flow0, diff);
    let (dh, k0, eor, ca) = (a.q("kJ/kmol"), a.q("1/min"), a.q("K"), a.q("kmol/m3"));
    let ratio = a.bin(Node::Div, eor, t);
    let neg = a.push(Node::Neg(ratio));
    let arrhenius = a.call(Function::Exp, &[neg]);
    let minus_dh = a.push(Node::Neg(dh));
    let r0 = a.bin(Node::Mul, minus_dh, v);
    let r1 = a.bin(Node::Mul, r0, k0);
    let r2 = a.bin(Node::Mul, r1, arrhenius);
    let reaction = a.bin(Node::Mul, r2, ca);
    let (ua, tc) = (a.q("kJ/min/K"), a.q("K"));
    let cool_diff = a.bin(Node::Sub, tc, t);
    let cooling = a.bin(Node::Mul, ua, cool_diff);
    let rhs0 = a.bin(Node::Add, flow, reaction);
    let rhs = a.bin(Node::Add, rhs0, cooling);
    let watt = d([2, 1, -3, 0, 0, 0, 0]);
    assert_eq!(check_equation(&a, lhs, rhs), Ok(Some(watt)));
    assert_eq!(dim_of(&a, arrhenius), Dimension::DIMENSIONLESS);
}

#[test]
fn valve_law_with_square_root() {
    // F = Cv*SQRT(M) with Cv in kmol^0.5/min and M in kmol: mol/s on both sides.
    let mut a = Arena::default();
    let (f, cv, m) = (a.q("kmol/min"), a.q("kmol^0.5/min"), a.q("kmol"));
    let root = a.call(Function::Sqrt, &[m]);
    let rhs = a.bin(Node::Mul, cv, root);
    assert_eq!(
        check_equation(&a, f, rhs),
        Ok(Some(d([0, 0, -1, 0, 0, 1, 0])))
    );
    // Also as M^0.5 and M^(1/2) (a constant-folded exponent).
    let half = a.num(0.5);
    let p = a.bin(Node::Pow, m, half);
    let (one, two) = (a.num(1.0), a.num(2.0));
    let frac = a.bin(Node::Div, one, two);
    let p2 = a.bin(Node::Pow, m, frac);
    assert_eq!(dim_of(&a, p), dim_of(&a, root));
    assert_eq!(dim_of(&a, p2), dim_of(&a, root));
}

#[test]
fn function_arguments_must_be_dimensionless() {
    let mut a = Arena::default();
    let t = a.q("K");
    let bad = a.call(Function::Exp, &[t]);
    assert_eq!(
        infer(&a, bad),
        Err(DimensionError::NotDimensionless {
            at: bad,
            function: Function::Exp,
            dimension: Dimension::TEMPERATURE
        })
    );
    let msg = infer(&a, bad).unwrap_err().to_string();
    assert_eq!(msg, "the argument of EXP must be dimensionless, but is K");
    for f in [
        Function::Log,
        Function::Log10,
        Function::Sin,
        Function::Cos,
        Function::Tan,
        Function::Tanh,
    ] {
        let c = a.call(f, &[t]);
        assert!(matches!(
            infer(&a, c),
            Err(DimensionError::NotDimensionless { .. })
        ));
    }
    let two = a.call(Function::Exp, &[t, t]);
    assert!(matches!(
        infer(&a, two),
        Err(DimensionError::Arity { found: 2, .. })
    ));
    let sgn = a.call(Function::Sgn, &[t]);
    assert_eq!(dim_of(&a, sgn), Dimension::DIMENSIONLESS);
    let abs = a.call(Function::Abs, &[t]);
    assert_eq!(dim_of(&a, abs), Dimension::TEMPERATURE);
}

#[test]
fn mismatches_name_both_dimensions() {
    let mut a = Arena::default();
    let (x, t) = (a.q("m"), a.q("s"));
    let sum = a.bin(Node::Add, x, t);
    assert_eq!(
        infer(&a, sum),
        Err(DimensionError::Mismatch {
            at: sum,
            operation: "+",
            left: Dimension::LENGTH,
            right: Dimension::TIME
        })
    );
    let (mass_flow, molar_flow) = (a.q("kg/s"), a.q("kmol/h"));
    let err = check_equation(&a, mass_flow, molar_flow).unwrap_err();
    assert_eq!(
        err.to_string(),
        "the two sides of the equation differ: left side is kg/s, right side is mol/s"
    );
    let min = a.call(Function::Min, &[x, x, t]);
    assert!(matches!(
        infer(&a, min),
        Err(DimensionError::Mismatch {
            operation: "MIN",
            ..
        })
    ));
    let max = a.call(Function::Max, &[x, x]);
    assert_eq!(dim_of(&a, max), Dimension::LENGTH);
}

#[test]
fn literal_zero_fits_any_dimension_other_literals_are_dimensionless() {
    let mut a = Arena::default();
    let (fin, fout) = (a.q("kmol/min"), a.q("kmol/min"));
    let balance = a.bin(Node::Sub, fin, fout);
    let zero = a.num(0.0);
    assert_eq!(
        check_equation(&a, balance, zero),
        Ok(Some(d([0, 0, -1, 0, 0, 1, 0])))
    );
    let one = a.num(1.0);
    assert!(matches!(
        check_equation(&a, balance, one),
        Err(DimensionError::Equation { .. })
    ));
    let plus_one = a.bin(Node::Add, fin, one);
    assert!(matches!(
        infer(&a, plus_one),
        Err(DimensionError::Mismatch { .. })
    ));
    let zero_times = a.bin(Node::Mul, zero, fin);
    assert_eq!(infer(&a, zero_times), Ok(Inferred::Zero));
}

#[test]
fn powers_need_constant_dimensionless_exponents() {
    let mut a = Arena::default();
    let (x, y, len) = (a.q("m"), a.q("-"), a.q("m"));
    let two = a.num(2.0);
    let sq = a.bin(Node::Pow, x, two);
    assert_eq!(dim_of(&a, sq), d([2, 0, 0, 0, 0, 0, 0]));
    let xy = a.bin(Node::Pow, x, y);
    assert_eq!(
        infer(&a, xy),
        Err(DimensionError::NonConstantExponent {
            at: xy,
            base: Dimension::LENGTH
        })
    );
    let yy = a.bin(Node::Pow, y, y);
    assert_eq!(dim_of(&a, yy), Dimension::DIMENSIONLESS);
    let x_len = a.bin(Node::Pow, y, len);
    assert!(matches!(
        infer(&a, x_len),
        Err(DimensionError::DimensionedExponent { .. })
    ));
    let pi = a.num(std::f64::consts::PI);
    let x_pi = a.bin(Node::Pow, x, pi);
    assert!(matches!(
        infer(&a, x_pi),
        Err(DimensionError::IrrationalExponent { .. })
    ));
    // A constant parameter as exponent.
    let n = a.push(Node::Q(Dimension::DIMENSIONLESS, Some(3.0)));
    let cube = a.bin(Node::Pow, x, n);
    assert_eq!(dim_of(&a, cube), d([3, 0, 0, 0, 0, 0, 0]));
}

#[test]
fn derivatives_and_time() {
    let mut a = Arena::default();
    let (x, v) = (a.q("km"), a.q("m/h"));
    let dx = a.push(Node::Der(x));
    assert_eq!(
        check_equation(&a, dx, v),
        Ok(Some(d([1, 0, -1, 0, 0, 0, 0])))
    );
    let time = a.push(Node::Time);
    let dist = a.bin(Node::Mul, v, time);
    assert_eq!(check_equation(&a, dist, x), Ok(Some(Dimension::LENGTH)));
}

#[test]
fn a_sum_of_200_000_terms_does_not_overflow_the_stack() {
    let mut a = Arena::default();
    let x = a.q("kmol");
    let mut acc = x;
    for _ in 0..200_000 {
        acc = a.bin(Node::Add, acc, x);
    }
    assert_eq!(dim_of(&a, acc), Dimension::AMOUNT);
}
