//! `gmpc study`: the flash-separation study cut at 36 s (the first set-point step, 0.5 → 0.4,
//! and the PI loop's overshoot): every file written, the figures' legends, the table's numbers
//! against metrics recomputed here from the CSVs (trapezoid rule on every row, independent of
//! the command's sampled rectangle rule), spec §7's qualitative behaviour as inequalities, and
//! the errors (unknown PROCESS, unwritable directory, a failed scheme among good ones).

use assert_cmd::Command;
use std::path::Path;

const FLASH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/flash.gpm");
const CSTR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/cstr_mpc.gpm");
const UNTIL: f64 = 36.0;

fn study(args: &[&str]) -> std::process::Output {
    Command::cargo_bin("gmpc")
        .unwrap()
        .arg("study")
        .args(args)
        .output()
        .unwrap()
}

/// Columns of a results CSV by name.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let mut cols = vec![Vec::new(); names.len()];
    for line in lines {
        for (c, cell) in cols.iter_mut().zip(line.split(',')) {
            c.push(cell.parse::<f64>().unwrap());
        }
    }
    (names, cols)
}

fn column<'a>(names: &[String], cols: &'a [Vec<f64>], name: &str) -> &'a [f64] {
    let i = names
        .iter()
        .position(|n| n == name)
        .unwrap_or_else(|| panic!("no column {name} in {names:?}"));
    &cols[i]
}

/// (IAE, ISE, overshoot) of `y` against the set point `r` over the rows, by the trapezoid rule;
/// overshoot past `r` in the direction of the step from `before`.
fn recomputed(t: &[f64], y: &[f64], r: &[f64], before: f64) -> (f64, f64, f64) {
    let (mut iae, mut ise, mut over) = (0.0, 0.0, 0.0_f64);
    for k in 0..t.len() {
        let e = y[k] - r[k];
        let sign = (r[k] - before).signum();
        if r[k] != before {
            over = over.max(e * sign);
        }
        if k + 1 < t.len() {
            let (e1, h) = (y[k + 1] - r[k + 1], t[k + 1] - t[k]);
            iae += 0.5 * h * (e.abs() + e1.abs());
            ise += 0.5 * h * (e * e + e1 * e1);
        }
    }
    (iae, ise, over)
}

/// The rows of the table of `cv` in study.md, as cells.
fn table<'a>(md: &'a str, cv: &str) -> Vec<Vec<&'a str>> {
    let start = md
        .find(&format!("## {cv}\n"))
        .unwrap_or_else(|| panic!("no section {cv}"));
    md[start..]
        .lines()
        .skip(1)
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| ") && !l.starts_with("| scheme"))
        .map(|l| l.trim_matches('|').split('|').map(str::trim).collect())
        .collect()
}

/// (IAE, ISE, overshoot) of `label`'s `window` row.
fn row(rows: &[Vec<&str>], label: &str, window: &str) -> (f64, f64, f64) {
    let r = rows
        .iter()
        .find(|r| r[0] == label && r[1] == window)
        .unwrap_or_else(|| panic!("no row {label} {window} in {rows:?}"));
    (
        r[3].parse().unwrap(),
        r[4].parse().unwrap(),
        r[5].parse().unwrap(),
    )
}

fn close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * a.abs().max(b.abs()) + 1e-12,
        "{what}: table {a} vs recomputed {b}"
    );
}

/// Every file of the study, and the three legends in every figure.
fn assert_files_and_legends(out: &Path) {
    // The default schemes: the last PROCESS, then those with a CONTROLLER, in file order.
    for file in [
        "FlashPIScenario.csv",
        "FlashLMPC.csv",
        "FlashSLMPC.csv",
        "study.md",
        "study.json",
    ] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    for figure in ["level", "pressure", "liquid_flow", "vapour_flow"] {
        let svg = std::fs::read_to_string(out.join(format!("{figure}.svg"))).unwrap();
        for legend in ["\nPI\n", "\nLMPC\n", "\nSLMPC\n", "\ntime [s]\n"] {
            assert!(svg.contains(legend), "{figure}.svg lacks {legend:?}");
        }
    }
}

#[test]
fn the_flash_study_cut_at_the_first_step() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    let started = std::time::Instant::now();
    let run = study(&[
        FLASH,
        "--until",
        "36",
        "--labels",
        "PI,LMPC,SLMPC",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    eprintln!(
        "study cut at {UNTIL} s: {:.1} s",
        started.elapsed().as_secs_f64()
    );

    assert_files_and_legends(&out);
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(String::from_utf8_lossy(&run.stdout).contains(&md));

    // The table against the CSVs: level and pressure, each scheme, the one (cut) window.
    let window = format!("0–{UNTIL}");
    let schemes = [
        (
            "PI",
            "FlashPIScenario",
            ["F.LiquidControl.SP", "F.PressureControl.SP"],
        ),
        (
            "LMPC",
            "FlashLMPC",
            ["DrumMPC.F.Drum.level.target", "DrumMPC.F.Drum.P.target"],
        ),
        (
            "SLMPC",
            "FlashSLMPC",
            ["DrumMPC.F.Drum.level.target", "DrumMPC.F.Drum.P.target"],
        ),
    ];
    let mut level = Vec::new();
    let mut pressure = Vec::new();
    for (label, process, [level_sp, pressure_sp]) in schemes {
        let (names, cols) = csv(&out.join(format!("{process}.csv")));
        let t = column(&names, &cols, "time");
        assert!(
            (t[t.len() - 1] - UNTIL).abs() < 1e-9,
            "{process} ends at {}",
            t[t.len() - 1]
        );
        for (cv, sp, before, store) in [
            ("F.Drum.level", level_sp, 0.5, &mut level),
            ("F.Drum.P", pressure_sp, 69.0, &mut pressure),
        ] {
            let (iae, ise, over) = recomputed(
                t,
                column(&names, &cols, cv),
                column(&names, &cols, sp),
                before,
            );
            let rows = table(&md, cv);
            let (t_iae, t_ise, t_over) = row(&rows, label, &window);
            close(t_iae, iae, 0.02, &format!("{label} {cv} IAE"));
            close(t_ise, ise, 0.02, &format!("{label} {cv} ISE"));
            close(t_over, over, 0.01, &format!("{label} {cv} overshoot"));
            assert_eq!(row(&rows, label, "total"), (t_iae, t_ise, t_over));
            store.push((t_iae, t_over));
        }
    }
    let [(pi, pi_over), (lmpc, lmpc_over), (slmpc, slmpc_over)] = level[..] else {
        unreachable!()
    };
    // Spec §7: the MPC level IAE several times lower than PI's; SL-MPC ≈ LMPC (within 10 %);
    // PI overshoots much more; the MPC pressure deviation larger than the stiff PI loop's.
    assert!(pi > 3.0 * lmpc && pi > 3.0 * slmpc, "level IAE {level:?}");
    assert!((slmpc - lmpc).abs() < 0.1 * lmpc, "level IAE {level:?}");
    assert!(
        pi_over > 3.0 * lmpc_over.max(slmpc_over),
        "overshoot {level:?}"
    );
    assert!(
        pressure[0].0 < pressure[1].0 && pressure[0].0 < pressure[2].0,
        "{pressure:?}"
    );

    // The JSON carries the same metrics and names the set points found.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    let pi_level = &json["schemes"][0]["controlled"][1];
    assert_eq!(pi_level["name"], "F.Drum.level");
    assert_eq!(pi_level["setpoint"], "F.LiquidControl.SP");
    close(pi_level["total"]["iae"].as_f64().unwrap(), pi, 1e-6, "JSON");
}

#[test]
fn usage_errors_exit_2_before_any_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let run = study(&[
        FLASH,
        "--processes",
        "FlashLMPC,Nope",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("no PROCESS Nope") && stderr.contains("FlashPIScenario"),
        "{stderr}"
    );
    assert!(!out.exists());

    let file = dir.path().join("file");
    std::fs::write(&file, "").unwrap();
    let blocked = file.join("sub");
    let run = study(&[FLASH, "--out", blocked.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("cannot create"), "{stderr}");

    let run = study(&[FLASH, "--labels", "a,b", "--out", out.to_str().unwrap()]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--labels has 2 entries for 3"));

    let run = study(&[FLASH, "--until=-1", "--out", out.to_str().unwrap()]);
    assert_eq!(run.status.code(), Some(2));
}

#[test]
fn a_failed_scheme_is_named_and_the_others_kept() {
    // The CSTR of examples/cstr_mpc.gpm: its SL-MPC, an open-loop run compared against the
    // feed temperature (--setpoint), and a run that stops at t = 1 (Tc RESET above its bound).
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("cstr.gpm");
    let mut text = std::fs::read_to_string(CSTR).unwrap();
    for (name, reset) in [("Open", ""), ("Broken", "RESET R1.Tc := 700.0 ; END")] {
        text.push_str(&format!(
            "PROCESS {name}\n  UNIT R1 AS CSTR\n  ASSIGN\n    WITHIN R1 DO\n      F := 0.1 ;  Caf := 1.0 ;  \
             Tf := 350.0 ;  Tc := 300.0 ;\n    END\n  PRESET R1.T := 350.0 ;  R1.Ca := 0.5 ;\n  INITIAL \
             STEADY_STATE\n  SCHEDULE\n    SEQUENCE\n      CONTINUE FOR 1\n      {reset}\n      CONTINUE FOR 5\n    \
             END\nEND\n"
        ));
    }
    std::fs::write(&model, text).unwrap();
    let out = dir.path().join("s");
    let run = study(&[
        model.to_str().unwrap(),
        "--processes",
        "CSTR_SLMPC,Open,Broken",
        "--until",
        "2",
        "--setpoint",
        "R1.T=R1.Tf",
        "--figure",
        "temperature=R1.T",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("scheme Broken (PROCESS Broken) failed: t = 1"),
        "{stderr}"
    );
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(
        md.contains("| Broken | Broken | 1 |") && md.contains("FAILED"),
        "{md}"
    );
    let rows = table(&md, "R1.T");
    assert!(
        rows.iter().any(|r| r[0] == "CSTR_SLMPC" && r[1] == "total"),
        "{md}"
    );
    let open = rows.iter().find(|r| r[0] == "Open").unwrap();
    assert_eq!((open[1], open[2]), ("0–2", "350"));
    assert!(rows.iter().all(|r| r[0] != "Broken"));
    // The failed run's rows up to its failure are kept; its figure line is not drawn.
    let (names, cols) = csv(&out.join("Broken.csv"));
    assert_eq!(*column(&names, &cols, "time").last().unwrap(), 1.0);
    let svg = std::fs::read_to_string(out.join("temperature.svg")).unwrap();
    assert!(
        svg.contains("\nCSTR_SLMPC\n") && svg.contains("\nOpen\n") && !svg.contains("\nBroken\n")
    );
}
