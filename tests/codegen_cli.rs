//! `gmpc codegen` end to end: a problem file written by `gmpc_mpc::file` becomes `NAME_mpc.h`,
//! `NAME_mpc.c` and (with `--emit-test`) `main.c`, byte-identical to the library's output; the
//! files compile as strict C99 (when gcc is present); bad names, unreadable files, unwritable
//! directories and the unsupported `.gpm` form give clear errors.

use assert_cmd::Command;
use gmpc_mpc::cdal::Settings;
use gmpc_mpc::codegen::{ControllerSpec, generate};
use gmpc_mpc::file::problem_to_json;
use gmpc_mpc::test_problems::afti16;

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("binary")
}

fn problem_file(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("afti.json");
    std::fs::write(&path, problem_to_json(&afti16(10)).to_string()).unwrap();
    path
}

#[test]
fn writes_the_library_output_and_it_compiles() {
    let dir = tempfile::tempdir().unwrap();
    let file = problem_file(dir.path());
    let out = dir.path().join("gen");
    let result = gmpc()
        .arg("codegen")
        .arg(&file)
        .args(["--name", "afti", "--emit-test", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    // The problem file round-trips, so the CLI output equals the library's.
    let text = std::fs::read_to_string(&file).unwrap();
    let p = gmpc_mpc::file::parse_problem(&text).unwrap();
    let mut spec = ControllerSpec::new("afti", p, Settings::default());
    spec.source = format!("MPC problem file {}", file.display());
    let code = generate(&spec).unwrap();
    assert_eq!(
        std::fs::read_to_string(out.join("afti_mpc.h")).unwrap(),
        code.header
    );
    assert_eq!(
        std::fs::read_to_string(out.join("afti_mpc.c")).unwrap(),
        code.source
    );
    assert_eq!(
        std::fs::read_to_string(out.join("main.c")).unwrap(),
        code.test_main
    );
    if std::process::Command::new("gcc")
        .arg("--version")
        .output()
        .is_err()
    {
        eprintln!("SKIPPED: gcc not found; the generated files were not compiled");
        return;
    }
    let gcc = std::process::Command::new("gcc")
        .args([
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
        ])
        .arg(out.join("afti_mpc.c"))
        .arg(out.join("main.c"))
        .arg("-o")
        .arg(out.join("afti"))
        .arg("-lm")
        .output()
        .unwrap();
    assert!(
        gcc.status.success(),
        "{}",
        String::from_utf8_lossy(&gcc.stderr)
    );
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let file = problem_file(dir.path());
    let bad_name = gmpc()
        .arg("codegen")
        .arg(&file)
        .args(["--name", "my-controller", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(bad_name.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad_name.stderr).contains("not a C identifier"));

    let missing = gmpc()
        .arg("codegen")
        .arg(dir.path().join("nope.json"))
        .args(["--name", "c"])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("cannot read"));

    // A regular file where the output directory should be.
    let blocker = dir.path().join("blocker");
    std::fs::write(&blocker, "x").unwrap();
    let unwritable = gmpc()
        .arg("codegen")
        .arg(&file)
        .args(["--name", "c", "--out"])
        .arg(blocker.join("sub"))
        .output()
        .unwrap();
    assert_eq!(unwritable.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&unwritable.stderr).contains("cannot create"));

    let gpm = gmpc()
        .arg("codegen")
        .arg("examples/cstr_mpc.gpm")
        .args(["--name", "c"])
        .output()
        .unwrap();
    assert_eq!(gpm.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&gpm.stderr);
    assert!(
        msg.contains("not implemented") && msg.contains("--dump-qp"),
        "{msg}"
    );
}
