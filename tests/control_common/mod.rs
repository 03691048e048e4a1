//! Helpers of the CLI tests that simulate a source text (`tests/control_*.rs`, `reporting_cli.rs`,
//! `unit_array_cli.rs`, `port_array_cli.rs`): run `gmpc simulate` on it in a temporary directory
//! and read its results table; `cstr_loop` writes the CSTR loop of `streamed_results_cli.rs` and
//! `interrupt_cli.rs`.

#![allow(dead_code)] // each test file uses a different subset

use assert_cmd::Command;
use std::path::Path;

/// Writes `loop.gpm` into `dir`: PROCESS `Loop`, the CSTR of `examples/cstr.gpm` (used by
/// path) from its steady state at Tc = 300 K under a short-horizon temperature MPC
/// (SAMPLE 0.5, P20 C4, RATE 5, T target 350 K), with `solution` as its SOLUTIONPARAMETERS
/// and `sequence` inside its SCHEDULE's SEQUENCE (which first activates `TempCtl`).
pub fn cstr_loop(dir: &Path, solution: &str, sequence: &str) -> std::path::PathBuf {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/cstr.gpm");
    let text = format!(
        "USE \"{}\" ;
PROCESS Loop
  UNIT   R1 AS CSTR
  ASSIGN
    WITHIN R1 DO
      F := 0.1 ;  Caf := 1.0 ;  Tf := 350.0 ;  Tc := 300.0 ;
    END
  PRESET R1.T := 350.0 ;  R1.Ca := 0.5 ;
  INITIAL STEADY_STATE
  SOLUTIONPARAMETERS
    {solution}
  CONTROLLER TempCtl
    SAMPLE 0.5 ;  PREDICTION 20 ;  CONTROL 4 ;
    MANIPULATED  R1.Tc  LOWER 250.0  UPPER 350.0  RATE 5.0  MOVE_WEIGHT 0.1 ;
    CONTROLLED   R1.T   TARGET Tsp := 350.0  WEIGHT 1.0 ;
  END
  SCHEDULE
    SEQUENCE
      ACTIVATE TempCtl
      {sequence}
    END
END
",
        example.display()
    );
    let file = dir.join("loop.gpm");
    std::fs::write(&file, text).unwrap();
    file
}

pub fn example(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name);
    std::fs::read_to_string(p).unwrap()
}

/// Runs `gmpc simulate` on `source` (written to a temp dir); returns (success, stderr, table, dir).
pub fn run(
    source: &str,
    process: Option<&str>,
    extra: &[&str],
) -> (bool, String, Table, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("model.gpm");
    std::fs::write(&file, source).unwrap();
    let out = dir.path().join("out.csv");
    let mut cmd = Command::cargo_bin("gmpc").unwrap();
    cmd.current_dir(dir.path())
        .arg("simulate")
        .arg(&file)
        .arg("--out")
        .arg(&out);
    if let Some(p) = process {
        cmd.args(["--process", p]);
    }
    cmd.args(extra);
    let result = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr).into_owned();
    let table = std::fs::read_to_string(&out)
        .map(|t| Table::parse(&t))
        .unwrap_or_default();
    (result.status.success(), err, table, dir)
}

#[derive(Default, Debug)]
pub struct Table {
    pub names: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// The results table, read as any CSV reader would (RFC 4180: a field in double quotes
    /// may hold commas, `""` is one quote): the writers quote the names of 2-D array elements
    /// (`"G.n(1,2)"`). Every row must have as many fields as the header.
    pub fn parse(text: &str) -> Self {
        let mut lines = text.lines();
        let names = csv_fields(lines.next().unwrap());
        let rows: Vec<Vec<f64>> = lines
            .map(|l| csv_fields(l).iter().map(|v| v.parse().unwrap()).collect())
            .collect();
        assert!(rows.iter().all(|r| r.len() == names.len()), "{names:?}");
        Table { names, rows }
    }
    /// The last row at each distinct time (a sample whose move is exactly zero adds no row).
    pub fn last_per_time(&self, name: &str) -> Vec<f64> {
        let t = self.col("time");
        let v = self.col(name);
        (0..t.len())
            .filter(|&k| k + 1 == t.len() || t[k + 1] != t[k])
            .map(|k| v[k])
            .collect()
    }
    pub fn col(&self, name: &str) -> Vec<f64> {
        let i = self
            .names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.names));
        self.rows.iter().map(|r| r[i]).collect()
    }
}

/// The fields of one CSV line (RFC 4180); panics on a malformed quote.
fn csv_fields(line: &str) -> Vec<String> {
    let mut fields = vec![String::new()];
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        let field = fields.last_mut().unwrap();
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            '"' if quoted => {
                quoted = false;
                assert!(matches!(chars.peek(), None | Some(',')), "{line}");
            }
            '"' if field.is_empty() => quoted = true,
            ',' if !quoted => fields.push(String::new()),
            c => field.push(c),
        }
    }
    assert!(!quoted, "unclosed quote: {line}");
    fields
}

pub fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

pub fn with_options(src: &str, from: &str, to: &str) -> String {
    assert!(src.contains(from), "{from}");
    src.replace(from, to)
}

pub fn cstr_short() -> String {
    // SL-MPC on the CSTR with a moderate step (the example's second process runs linear MPC).
    let src = example("cstr_mpc.gpm");
    let end = src.find("PROCESS CSTR_LMPC").unwrap();
    pin_bdf(&src[..end].replace("Tsp := 390.0", "Tsp := 355.0").replace(
        "CONTINUE FOR 4\n      RESET TempCtl.Tsp := 360.0 ; END\n      CONTINUE FOR 4",
        "CONTINUE FOR 1",
    ))
}

/// The plant integrated by BDF (restarted at every sample), for comparisons of controller
/// variants: the default ESDIRK34 of controlled runs carries its step size across samples, so
/// input differences at round-off level (two QP solvers) change its step sequence and the loops
/// drift apart by its tolerance (2.4e-6 K on the CSTR where BDF keeps 1.2e-9).
pub fn pin_bdf(src: &str) -> String {
    let at = src
        .find("SOLUTIONPARAMETERS\n")
        .expect("SOLUTIONPARAMETERS")
        + 19;
    format!("{}    Solver := \"bdf\" ;\n{}", &src[..at], &src[at..])
}

pub fn expect_error(src: &str, code: &str, words: &str) {
    let (ok, err, _t, _d) = run(src, None, &[]);
    assert!(!ok, "should fail");
    assert!(err.contains(code) && err.contains(words), "{err}");
}
