//! `gmpc plot`: overlays of results files as SVG and PNG (legend per file, axis labels with
//! units), and clear errors for a missing column or a bad output extension.

use assert_cmd::Command;
use std::path::Path;

fn write_csv(path: &Path, scale: f64) {
    let mut text = String::from("time,a.x,a.y\n");
    for k in 0..=50 {
        let t = k as f64 * 0.2;
        text.push_str(&format!("{t},{},{}\n", scale * t.sin(), 69.0 + 1e-6 * t));
    }
    std::fs::write(path, text).unwrap();
}

fn plot(args: &[&str], files: &[&Path], out: &Path) -> std::process::Output {
    Command::cargo_bin("gmpc")
        .unwrap()
        .arg("plot")
        .args(files)
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn svg_and_png_overlay_files_with_legend_and_units() {
    let dir = tempfile::tempdir().unwrap();
    let (one, two) = (dir.path().join("pid.csv"), dir.path().join("mpc.csv"));
    write_csv(&one, 1.0);
    write_csv(&two, 0.5);
    let svg = dir.path().join("fig.svg");
    let out = plot(&["--vars", "a.x,a.y", "--units=-,bar"], &[&one, &two], &svg);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    for needle in [
        "\npid\n",
        "\nmpc\n",
        "\ntime [s]\n",
        "\na.y [bar]\n",
        "\na.x\n",
    ] {
        assert!(text.contains(needle), "SVG lacks {needle}");
    }
    let png = dir.path().join("fig.png");
    let out = plot(&["--vars", "a.x"], &[&one, &two], &png);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn a_missing_column_or_extension_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("r.csv");
    write_csv(&one, 1.0);
    let out = plot(&["--vars", "a.z"], &[&one], &dir.path().join("f.svg"));
    assert_eq!(
        out.status.code(),
        Some(2),
        "a --vars name not in the file: usage"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("no column `a.z`"));
    let out = plot(&["--vars", "a.x"], &[&one], &dir.path().join("f.pdf"));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains(".svg or .png"));
}
