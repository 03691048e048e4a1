//! The parameter-only blocks (`dae::hoist`): exactly the unknowns that depend on PARAMETERs
//! alone on a hand-written model (a chain with an algebraic loop, IFs on a parameter and on a
//! state, inputs, TIME), the flash flowsheet's feed (the blocks `--emit blt` lists first), and
//! the rewrite `with_fixed` checked against the original residuals evaluated independently.

use gmpc_compiler::dae::{self, FixError, FixedUnknown, ParameterBlocks, VarKind};
use gmpc_compiler::expr::{Leaf, VarId};
use gmpc_compiler::{CompiledProcess, Library, compile, emit};

const CHAIN: &str = r#"
TYPE
  Value = 1.0 : -1E6 : 1E6
END
MODEL Chain
  PARAMETER
    a AS REAL DEFAULT 2.0
    b AS REAL DEFAULT 3.0
  VARIABLE
    p1, p2, p3, s, q, h, Fin, Fout, g, m, r AS Value
  EQUATION
    p1 = a * b ;
    p2 * p2 = p1 + p3 ;
    p3 = p2 - 1 ;
    IF a > 1 THEN s = p2 ; ELSE s = -p2 ; END
    Fin = q + s ;
    $h = Fin - Fout ;
    Fout = p1 * h ;
    IF h > 1 THEN g = p1 ; ELSE g = p2 ; END
    m = p1 * TIME ;
    r = p3 * Fin ;
END
PROCESS Tank
  UNIT C AS Chain
  ASSIGN C.q := 1.0 ;
  INITIAL C.h = 1.0 ;
  SOLUTIONPARAMETERS UnitCheck := "off" ;
END
"#;

fn chain() -> CompiledProcess {
    compile(&Library::single("chain.gpm", CHAIN.to_string()), None)
        .unwrap_or_else(|d| panic!("{d:#?}"))
}

fn id(c: &CompiledProcess, name: &str) -> VarId {
    let i = c.dae.vars.iter().position(|v| v.name == name).unwrap();
    VarId(i as u32)
}

fn hoisted_names(c: &CompiledProcess, blocks: &ParameterBlocks) -> Vec<String> {
    let mut names: Vec<String> = blocks
        .pairs()
        .map(|(_, v)| c.dae.var(v).name.clone())
        .collect();
    names.sort();
    names
}

#[test]
fn exactly_the_parameter_only_unknowns_are_hoisted() {
    let c = chain();
    let blocks = dae::parameter_blocks(&c.dae, &c.structure);
    // p1 (a*b), the loop {p2, p3}, s (an IF on a parameter); not Fin (an input), Fout (the
    // state), g (an IF on the state), m (TIME), r (through Fin), nor $h.
    assert_eq!(hoisted_names(&c, &blocks), ["C.p1", "C.p2", "C.p3", "C.s"]);
    assert_eq!(blocks.n_unknowns(), 4);
    assert_eq!(blocks.blocks.len(), 3, "{blocks:?}");
    let loop_block = blocks
        .blocks
        .iter()
        .find(|b| b.unknowns.len() == 2)
        .unwrap();
    let mut loop_vars = loop_block.unknowns.clone();
    loop_vars.sort();
    assert_eq!(loop_vars, [id(&c, "C.p2"), id(&c, "C.p3")]);
    // BLT order: every block only reads unknowns of itself or earlier blocks.
    let mut known = vec![false; c.dae.vars.len()];
    for b in &blocks.blocks {
        for &v in &b.unknowns {
            known[v.0 as usize] = true;
        }
        let roots: Vec<_> = b
            .equations
            .iter()
            .map(|&e| c.dae.equations[e].residual)
            .collect();
        for leaf in c.dae.arena.leaves(&roots) {
            match leaf {
                Leaf::Var(v) => assert!(known[v.0 as usize], "{leaf:?} read before solved"),
                Leaf::Param(_) => {}
                other => panic!("{other:?} in a parameter-only block"),
            }
        }
    }
}

/// Values of the hand-solved chain: p1 = 6, p2² − p2 − 5 = 0 (positive root), p3 = p2 − 1.
fn chain_values(c: &CompiledProcess, blocks: &ParameterBlocks) -> Vec<FixedUnknown> {
    let p2 = (1.0 + 21f64.sqrt()) / 2.0;
    blocks
        .pairs()
        .map(|(equation, var)| {
            let value = match c.dae.var(var).name.as_str() {
                "C.p1" => 6.0,
                "C.p2" | "C.s" => p2,
                "C.p3" => p2 - 1.0,
                other => panic!("{other} hoisted"),
            };
            FixedUnknown {
                equation,
                var,
                value,
            }
        })
        .collect()
}

#[test]
fn with_fixed_keeps_ids_and_agrees_with_the_original_residuals() {
    let c = chain();
    let blocks = dae::parameter_blocks(&c.dae, &c.structure);
    let fixed = chain_values(&c, &blocks);
    let h = c.dae.with_fixed(&fixed).unwrap();
    assert_eq!(h.vars.len(), c.dae.vars.len());
    assert_eq!(h.states, c.dae.states);
    assert_eq!(h.algebraics, c.dae.algebraics);
    assert_eq!(h.inputs, c.dae.inputs);
    assert_eq!(h.equations.len(), c.dae.equations.len());
    assert_eq!(h.kinds, c.dae.kinds);
    let value_of = |v: VarId| fixed.iter().find(|f| f.var == v).map(|f| f.value);
    for f in &fixed {
        assert_eq!(h.var(f.var).default, f.value, "the guess is the value");
        // The hoisted row is `z − c`: its only leaf is z, zero at c, slope 1.
        let r = h.equations[f.equation].residual;
        assert_eq!(h.arena.leaves(&[r]), [Leaf::Var(f.var)]);
        let at = |x: f64| h.arena.eval_f64(r, &mut |_| x);
        assert_eq!(at(f.value), 0.0);
        assert!((at(f.value + 1.0) - 1.0).abs() < 1e-12);
    }
    // Every other residual reads no hoisted unknown and equals the original one at any point
    // where the hoisted unknowns take their values (the original evaluated independently).
    let point = |leaf: Leaf| match leaf {
        Leaf::Var(v) => value_of(v).unwrap_or(0.3 + 0.1 * f64::from(v.0)),
        Leaf::Der(v) => -0.7 + 0.05 * f64::from(v.0),
        Leaf::Param(p) => c.dae.params[p.0 as usize].value,
        Leaf::Time => 1.25,
    };
    let mut checked = 0;
    for (i, (new, old)) in h.equations.iter().zip(&c.dae.equations).enumerate() {
        if fixed.iter().any(|f| f.equation == i) {
            continue;
        }
        for leaf in h.arena.leaves(&[new.residual]) {
            if let Leaf::Var(v) = leaf {
                assert!(value_of(v).is_none(), "equation {i} still reads {leaf:?}");
            }
        }
        let a = h.arena.eval_f64(new.residual, &mut { point });
        let b = c.dae.arena.eval_f64(old.residual, &mut { point });
        assert!(
            (a - b).abs() <= 1e-14 * b.abs().max(1.0),
            "equation {i}: {a} vs {b}"
        );
        checked += 1;
    }
    assert_eq!(checked, c.dae.equations.len() - fixed.len());
    // Still a valid index-1 DAE with the same unknowns.
    let analysis = dae::analyze(&h).unwrap();
    assert_eq!(analysis.unknowns, c.structure.unknowns);
}

#[test]
fn with_fixed_refuses_bad_lists() {
    let c = chain();
    let blocks = dae::parameter_blocks(&c.dae, &c.structure);
    let good = chain_values(&c, &blocks);
    let mut twice = good.clone();
    twice.push(good[0]);
    assert!(matches!(c.dae.with_fixed(&twice), Err(FixError::Twice(_))));
    let state = FixedUnknown {
        var: id(&c, "C.h"),
        ..good[0]
    };
    assert_eq!(
        c.dae.with_fixed(&[state]).err(),
        Some(FixError::NotAlgebraic("C.h".into()))
    );
    let input = FixedUnknown {
        var: id(&c, "C.q"),
        ..good[0]
    };
    assert!(matches!(
        c.dae.with_fixed(&[input]),
        Err(FixError::NotAlgebraic(_))
    ));
    let nan = FixedUnknown {
        value: f64::NAN,
        ..good[0]
    };
    assert!(matches!(
        c.dae.with_fixed(&[nan]),
        Err(FixError::NotFinite { .. })
    ));
    let missing = FixedUnknown {
        equation: 10_000,
        ..good[0]
    };
    assert_eq!(
        c.dae.with_fixed(&[missing]).err(),
        Some(FixError::NoEquation(10_000))
    );
    assert_eq!(c.dae.kind(id(&c, "C.q")), VarKind::Input);
}

#[test]
fn the_subsystem_holds_the_hoisted_equations_only() {
    let c = chain();
    let blocks = dae::parameter_blocks(&c.dae, &c.structure);
    let sub = c.dae.parameter_subsystem(&blocks);
    assert!(sub.states.is_empty());
    assert_eq!(sub.n_unknowns(), 4);
    assert_eq!(sub.equations.len(), 4);
    let a = dae::analyze(&sub).unwrap();
    assert_eq!(a.report.blocks.len(), blocks.blocks.len());
}

/// Besides the feed (`F.Feed.*`, the leading `--emit blt` blocks b0–b39), the unknowns set by
/// the feed and parameters alone: the pipe's friction factor and inlet, the product pressures
/// (ASSIGN-free boundary parameters) and the drum's inlet composition and enthalpy.
const FLASH_HOISTED_OUTSIDE_FEED: [&str; 16] = [
    "F.Drum.hin",
    "F.Drum.zin(1)",
    "F.Drum.zin(2)",
    "F.Drum.zin(3)",
    "F.Drum.zin(4)",
    "F.Drum.zin(5)",
    "F.Drum.zin(6)",
    "F.Drum.zin(7)",
    "F.Drum.zin(8)",
    "F.GasProduct.P",
    "F.LiquidProduct.P",
    "F.P1.Pin",
    "F.P1.f",
    "F.P1.rho_in",
    "F.V1.Pout",
    "F.V2.Pout",
];

#[test]
fn the_flash_feed_is_the_leading_blt_blocks() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let lib = Library::single("flash.gpm", std::fs::read_to_string(path).unwrap());
    let c = compile(&lib, Some("FlashSLMPC")).unwrap_or_else(|d| panic!("{d:?}"));
    let blocks = dae::parameter_blocks(&c.dae, &c.structure);
    // `gmpc compile --emit blt`: the blocks whose unknowns are all `F.Feed.*` come first.
    let blt = emit::blt(&c.dae, &c.structure);
    let feed_lines: Vec<&str> = blt
        .lines()
        .skip(1)
        .take_while(|l| {
            let (_, unknowns) = l.split_once(" -> ").unwrap();
            unknowns.split(", ").all(|u| u.starts_with("F.Feed."))
        })
        .collect();
    let feed_unknowns: usize = feed_lines
        .iter()
        .map(|l| l.split_once(" -> ").unwrap().1.split(", ").count())
        .sum();
    assert_eq!(feed_lines.len(), 40, "{blt}");
    assert_eq!(feed_unknowns, 120);
    for (b, line) in blocks.blocks.iter().zip(&feed_lines) {
        let eqs: Vec<String> = b.equations.iter().map(|e| format!("e{e}")).collect();
        assert!(line.contains(&format!(": {} ->", eqs.join(" "))), "{line}");
    }
    let mut outside: Vec<String> = blocks.blocks[feed_lines.len()..]
        .iter()
        .flat_map(|b| b.unknowns.iter().map(|&v| c.dae.var(v).name.clone()))
        .collect();
    outside.sort();
    assert_eq!(outside, FLASH_HOISTED_OUTSIDE_FEED);
    assert_eq!(blocks.n_unknowns(), 120 + 16);
}
