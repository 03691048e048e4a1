//! `E208` (a PROCESS with states and no INITIAL section) names the states of the index-1 DAE
//! the run integrates, counted after index reduction: an index-2 model with two variables
//! under `$` and a constraint between them has one state left, and the run starts that one at
//! its default while the other follows from the constraint (checked on the results).

use assert_cmd::Command;
use serde_json::Value;

/// x' = k (z − x), y' = 2k (z − y), x + y = 1: index 2 (the constraint holds no algebraic
/// variable); differentiating it once determines z, and a dummy derivative makes x algebraic.
const INDEX_TWO: &str = r#"TYPE
  Amount = 0.5 : -10 : 10 UNIT = "mol"
END
MODEL Split
  PARAMETER
    k AS REAL DEFAULT 1.0 UNIT = "1/s"
  VARIABLE
    x AS Amount
    y AS Amount DEFAULT 0.3
    z AS Amount
  EQUATION
    $x = k * (z - x) ;
    $y = 2 * k * (z - y) ;
    x + y = 1 ;
END
PROCESS Run
  UNIT m AS Split
  SCHEDULE
    CONTINUE FOR 1
END
"#;

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("binary")
}

#[test]
fn e208_lists_the_states_left_after_index_reduction() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("split.gpm");
    std::fs::write(&model, INDEX_TWO).unwrap();
    let out = gmpc()
        .arg("check")
        .arg(&model)
        .args(["--format", "json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "warnings only");
    let all: Value = serde_json::from_slice(&out.stdout).unwrap();
    let codes: Vec<&str> = all
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["code"].as_str().unwrap())
        .collect();
    assert_eq!(codes, ["E208", "E207"], "{all:#}");
    let e208 = &all[0];
    // Before the reduction both x and y are under `$`; after it only y is a state.
    assert_eq!(
        e208["message"],
        "no INITIAL section: the state starts at its default (m.y = 0.3)"
    );
    assert_eq!(
        e208["secondary"][0]["message"],
        "`m.y` is a differential state"
    );
    assert_eq!(e208["secondary"][0]["line"], 9, "y's declaration");
    assert!(
        e208["hint"]
            .as_str()
            .unwrap()
            .contains("`INITIAL m.y = 0.3 ;`")
    );
    assert!(all[1]["message"].as_str().unwrap().contains("states m.y"));

    // The run does what the warning says: y starts at 0.3, x = 1 − y from the constraint (not
    // its default 0.5).
    let csv = dir.path().join("split.csv");
    let run = gmpc()
        .arg("simulate")
        .arg(&model)
        .arg("--out")
        .arg(&csv)
        .args(["--vars", "m.x,m.y"])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let first: Vec<f64> = text
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(first[0], 0.0);
    assert!((first[2] - 0.3).abs() < 1e-12, "{text}");
    assert!((first[1] - 0.7).abs() < 1e-9, "{text}");
}
