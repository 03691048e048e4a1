//! The cost of events and of watching for them, through the schedule runner (`run`):
//!
//! - `relay`: the relay oscillator `x'' = -a sgn(x)` (IF on `x <= 0`) over 100 s, 44 located
//!   switches (each a bracket search of probe integrations, a re-initialisation and a fresh
//!   integrator); the time per event is the run's time over 44 minus the share of the
//!   integration itself.
//! - `weirs_watched` / `weirs_plain`: 20 weir tanks under a sinusoidal inflow whose crests are
//!   out of reach (20 IFs that never switch) against the same model with the else-branch
//!   written out: the difference is the monitoring overhead (monitoring intervals, the step
//!   scan's end values, slopes and reach tests of `runtime/src/events.rs`).
//!
//! `cargo bench -p gmpc-runtime --bench events`

use gmpc_compiler::{CompiledProcess, Library, compile};
use gmpc_runtime::{CompiledDae, RunSettings, run};

fn main() {
    divan::main();
}

fn compiled(text: &str) -> CompiledProcess {
    let mut lib = Library::new();
    lib.add("bench.gpm".to_string(), text.to_string());
    compile(&lib, None).unwrap_or_else(|d| panic!("the bench model does not compile: {d:?}"))
}

/// Run `process` once; the number of IF switches and integrator steps.
fn run_once(model: &CompiledDae<'_>, process: &CompiledProcess, settings: &RunSettings) -> usize {
    let o = run(model, &process.procedure, settings, &mut |_| {});
    assert!(o.error.is_none(), "{:?}", o.error);
    divan::black_box(o.switches + o.statistics.steps)
}

const RELAY: &str = r#"
TYPE
  Position = 0.0 : -1E6 : 1E6 UNIT = "m"
  Velocity = 0.0 : -1E6 : 1E6 UNIT = "m/s"
  Acceleration = 0.0 : -1E6 : 1E6 UNIT = "m/s2"
END
MODEL Relay
  PARAMETER
    a AS REAL DEFAULT 2.0 UNIT = "m/s2"
  VARIABLE
    x AS Position
    v AS Velocity
    F AS Acceleration
  EQUATION
    $x = v ;
    $v = F ;
    IF x <= 0 THEN
      F = a ;
    ELSE
      F = -a ;
    END
END
PROCESS Oscillate
  UNIT R AS Relay
  INITIAL
    R.x = 1.3 ;
    R.v = 0 ;
  SOLUTIONPARAMETERS
    RelTol := 1E-8 ;  AbsTol := 1E-10 ;  ReportingInterval := 1 ;  EndTime := 100 ;
END
"#;

#[divan::bench]
fn relay(bencher: divan::Bencher) {
    let process = compiled(RELAY);
    let model = CompiledDae::new(&process.dae).expect("adapter");
    let settings = RunSettings::from_procedure(&process.procedure).expect("settings");
    let o = run(&model, &process.procedure, &settings, &mut |_| {});
    assert_eq!(o.switches, 44, "{:?}", o.error);
    bencher.bench_local(|| run_once(&model, &process, &settings));
}

/// 20 tanks, inflow `F0 + F1 SIN(TIME)`; `outflow` is the outflow equation of tank `i`.
fn weirs(outflow: &str) -> String {
    format!(
        r#"
TYPE
  Level = 0.5 : 0.0 : 100.0 UNIT = "m"
  VolFlow = 0.0 : -100.0 : 100.0 UNIT = "m3/s"
END
MODEL Weirs
  PARAMETER
    A AS REAL DEFAULT 2.0 UNIT = "m2"
    k AS REAL DEFAULT 0.5 UNIT = "m2/s"
    hw AS REAL DEFAULT 50.0 UNIT = "m"
    F0 AS REAL DEFAULT 0.3 UNIT = "m3/s"
    F1 AS REAL DEFAULT 0.2 UNIT = "m3/s"
    w AS REAL DEFAULT 1.0 UNIT = "1/s"
  VARIABLE
    h AS ARRAY(20) OF Level
    Fout AS ARRAY(20) OF VolFlow
  EQUATION
    FOR i := 1 TO 20 DO
      A * $h(i) = F0 + F1 * SIN(w * TIME + i) - Fout(i) ;
      {outflow}
    END
END
PROCESS Fill
  UNIT W AS Weirs
  INITIAL
    FOR i := 1 TO 20 DO
      W.h(i) = 0.45 ;
    END
  SOLUTIONPARAMETERS
    RelTol := 1E-8 ;  AbsTol := 1E-10 ;  ReportingInterval := 1 ;  EndTime := 100 ;
END
"#
    )
}

fn bench_weirs(bencher: divan::Bencher, outflow: &str) {
    let process = compiled(&weirs(outflow));
    let model = CompiledDae::new(&process.dae).expect("adapter");
    let settings = RunSettings::from_procedure(&process.procedure).expect("settings");
    bencher.bench_local(|| run_once(&model, &process, &settings));
}

#[divan::bench]
fn weirs_watched(bencher: divan::Bencher) {
    bench_weirs(
        bencher,
        "IF h(i) > hw THEN Fout(i) = k * (h(i) - hw) ; ELSE Fout(i) = 0 * k * h(i) ; END",
    );
}

#[divan::bench]
fn weirs_plain(bencher: divan::Bencher) {
    bench_weirs(bencher, "Fout(i) = 0 * k * h(i) ;");
}
