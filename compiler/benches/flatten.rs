//! Flatten + analyse a generated distributed model: a chain of `n` well-mixed cells (a
//! discretised plug-flow vessel), each a UNIT instance of `Cell` with two states (holdup M and
//! temperature T) and three algebraic variables; the parent links cell `i` to cell `i-1` with FOR
//! loops over the unit array. Five equations per cell, every one unit-checked.
//!
//! Timed: [`gmpc_compiler::compile`] on an already parsed library — resolution, instantiation,
//! FOR unrolling, the unit check, classification, the count check, matching, Dulmage–Mendelsohn,
//! the index-1 check and the BLT order. `parse` times the front end on the same text, for
//! reference.
//!
//! Run: `cargo bench -p gmpc-compiler --bench flatten`

use gmpc_compiler::{Library, compile};

fn main() {
    divan::main();
}

const EQUATIONS_PER_CELL: usize = 5;

/// The source of a chain with about `n_eqs` equations.
fn chain_source(n_eqs: usize) -> String {
    let cells = n_eqs / EQUATIONS_PER_CELL;
    format!(
        r#"
TYPE
  Moles = 10.0 : 0.0 : 1E5 UNIT = "kmol"
  MolarFlow = 1.0 : 0.0 : 1E3 UNIT = "kmol/s"
  Temperature = 350.0 : 250.0 : 600.0 UNIT = "K"
END
MODEL Cell
  PARAMETER
    Cv AS REAL DEFAULT 0.5 UNIT = "kmol^0.5/s"
    UA AS REAL DEFAULT 0.1 UNIT = "kmol/s"
    Tw AS REAL DEFAULT 300 UNIT = "K"
  VARIABLE
    M AS Moles
    T, Tin AS Temperature
    F, Fin AS MolarFlow
  EQUATION
    $M = Fin - F ;
    F = Cv * SQRT(M) ;
    M * $T = Fin * (Tin - T) + UA * (Tw - T) ;
END
MODEL Chain
  PARAMETER
    N AS INTEGER DEFAULT {cells}
  UNIT
    c AS ARRAY(N) OF Cell
  VARIABLE
    Feed AS MolarFlow
    Tfeed AS Temperature
  EQUATION
    c(1).Fin = Feed ;
    c(1).Tin = Tfeed ;
    FOR i := 2 TO N DO
      c(i).Fin = c(i-1).F ;
      c(i).Tin = c(i-1).T ;
    END
END
PROCESS Run
  UNIT P AS Chain
  ASSIGN P.Feed := 1.0 ; P.Tfeed := 330.0 ;
END
"#
    )
}

#[divan::bench(args = [10_000, 30_000, 100_000], sample_count = 5, sample_size = 1)]
fn flatten_and_analyse(bencher: divan::Bencher, n_eqs: usize) {
    let text = chain_source(n_eqs);
    bencher
        .with_inputs(|| Library::single("chain.gpm", text.clone()))
        .bench_local_refs(|lib| {
            let compiled = compile(lib, None).expect("the chain compiles");
            assert_eq!(compiled.dae.equations.len(), n_eqs / EQUATIONS_PER_CELL * 5);
            compiled
        });
}

#[divan::bench(args = [10_000, 30_000, 100_000], sample_count = 5, sample_size = 1)]
fn parse(bencher: divan::Bencher, n_eqs: usize) {
    let text = chain_source(n_eqs);
    bencher.bench_local(|| Library::single("chain.gpm", text.clone()));
}
