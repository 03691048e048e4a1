//! End-to-end tests of `gmpc check` and `gmpc compile --emit ast`: exit codes (0 clean, 1 user
//! errors, 2 usage or IO errors), the JSON diagnostics format, and the canonical AST output.

use assert_cmd::Command;
use std::path::PathBuf;

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("the gmpc binary is built")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn temp_file(name: &str, contents: &[u8]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    std::fs::write(&path, contents).expect("write temp file");
    (dir, path)
}

#[test]
fn the_examples_check_clean() {
    gmpc()
        .arg("check")
        .arg(root().join("examples/cstr.gpm"))
        .arg(root().join("examples/flowsheet.gpm"))
        .assert()
        .code(0);
}

#[test]
fn errors_exit_1_with_a_rendered_report() {
    let (_dir, path) = temp_file("bad.gpm", b"MODEL M\n  EQUATIONS\n    x = 1\nEND\n");
    let out = gmpc()
        .arg("check")
        .arg(&path)
        .assert()
        .code(1)
        .get_output()
        .clone();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("E003"), "{stderr}");
    assert!(stderr.contains("did you mean EQUATION?"), "{stderr}");
    assert!(stderr.contains("E002"), "{stderr}");
    assert!(stderr.contains("bad.gpm:2:3"), "{stderr}");
}

#[test]
fn json_output_carries_code_position_range_and_hint() {
    let text = b"MODEL M\n  EQUATIONS\n    x = 1 ;\nEND\n";
    let (_dir, path) = temp_file("bad.gpm", text);
    let out = gmpc()
        .args(["check", "--format", "json"])
        .arg(&path)
        .assert()
        .code(1)
        .get_output()
        .clone();
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    let diags = json.as_array().expect("an array");
    assert_eq!(diags.len(), 1);
    let d = &diags[0];
    assert_eq!(d["code"], "E003");
    assert_eq!(d["severity"], "error");
    assert_eq!(d["line"], 2);
    assert_eq!(d["column"], 3);
    assert_eq!(d["start"], 10);
    assert_eq!(d["end"], 19);
    assert_eq!(&text[10..19], b"EQUATIONS");
    assert_eq!(d["hint"], "did you mean EQUATION?");
    assert!(d["file"].as_str().expect("file").ends_with("bad.gpm"));
}

#[test]
fn json_output_of_a_clean_file_is_an_empty_array() {
    let out = gmpc()
        .args(["check", "--format", "json"])
        .arg(root().join("examples/cstr.gpm"))
        .assert()
        .code(0)
        .get_output()
        .clone();
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    assert_eq!(json, serde_json::json!([]));
}

#[test]
fn a_missing_file_exits_2_and_usage_errors_exit_2() {
    gmpc()
        .args(["check", "/nonexistent/model.gpm"])
        .assert()
        .code(2);
    gmpc().arg("check").assert().code(2);
    gmpc()
        .args(["check", "--format", "yaml", "x.gpm"])
        .assert()
        .code(2);
    gmpc()
        .args(["compile", "--emit", "nonsense"])
        .arg(root().join("examples/cstr.gpm"))
        .assert()
        .code(2);
}

#[test]
fn invalid_utf8_and_empty_files_are_diagnostics_not_crashes() {
    let (_d1, bad) = temp_file("bin.gpm", b"MODEL M\n\xff\xfe\nEND\n");
    let out = gmpc()
        .arg("check")
        .arg(&bad)
        .assert()
        .code(1)
        .get_output()
        .clone();
    assert!(String::from_utf8_lossy(&out.stderr).contains("E012"));
    let (_d2, empty) = temp_file("empty.gpm", b"");
    let out = gmpc()
        .arg("check")
        .arg(&empty)
        .assert()
        .code(0)
        .get_output()
        .clone();
    assert!(String::from_utf8_lossy(&out.stderr).contains("E013"));
}

#[test]
fn deep_nesting_is_reported_not_a_crash() {
    let text = format!(
        "MODEL M EQUATION x = {}1{} ; END",
        "(".repeat(200_000),
        ")".repeat(200_000)
    );
    let (_dir, path) = temp_file("deep.gpm", text.as_bytes());
    let out = gmpc()
        .arg("check")
        .arg(&path)
        .assert()
        .code(1)
        .get_output()
        .clone();
    assert!(String::from_utf8_lossy(&out.stderr).contains("E011"));
}

#[test]
fn compile_emit_ast_prints_canonical_source_that_checks_clean() {
    let out = gmpc()
        .args(["compile", "--emit", "ast"])
        .arg(root().join("examples/flowsheet.gpm"))
        .assert()
        .code(0)
        .get_output()
        .clone();
    let printed = String::from_utf8(out.stdout).expect("UTF-8");
    assert!(printed.starts_with("TYPE\n"));
    assert!(printed.contains("MODEL LiquidCSTR\n"));
    let (_dir, path) = temp_file("printed.gpm", printed.as_bytes());
    gmpc().arg("check").arg(&path).assert().code(0);
    // Printing the printed file gives the same text.
    let again = gmpc()
        .args(["compile", "--emit", "ast"])
        .arg(&path)
        .assert()
        .code(0)
        .get_output()
        .clone();
    assert_eq!(String::from_utf8(again.stdout).expect("UTF-8"), printed);
}

#[test]
fn compile_with_errors_prints_diagnostics_and_exits_1() {
    let (_dir, path) = temp_file("bad.gpm", b"MODEL M EQUATION x = ; END");
    let out = gmpc()
        .args(["compile", "--emit", "ast"])
        .arg(&path)
        .assert()
        .code(1)
        .get_output()
        .clone();
    assert!(out.stdout.is_empty());
}

#[test]
fn help_and_version() {
    for sub in [
        &["--help"][..],
        &["check", "--help"],
        &["compile", "--help"],
    ] {
        gmpc().args(sub).assert().code(0);
    }
    let out = gmpc()
        .arg("--version")
        .assert()
        .code(0)
        .get_output()
        .clone();
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("gmpc "));
}
