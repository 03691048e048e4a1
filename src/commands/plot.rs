//! `gmpc plot results.csv [more.csv …] --vars a,b [--units bar,-] --out fig.svg|fig.png`:
//! overlays the trajectories of several results files, one panel per variable, one line and
//! legend entry per file, `time [s]` on the x axis and `name [unit]` on the y axis.
//!
//! Why plotters without its default features: the defaults need the fontconfig and freetype C
//! libraries. The SVG and bitmap backends with `ab_glyph` are pure Rust, and the font is a
//! vendored DejaVuSans (`assets/`, licence alongside) registered at start-up.

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `gmpc plot`.
#[derive(clap::Args)]
pub struct PlotArgs {
    /// Results files (CSV from `gmpc simulate`, `time` first)
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Variables to plot (full dotted names, comma-separated, `G.n(1,2)` one name), one panel
    /// each
    #[arg(long, required = true)]
    pub vars: Vec<String>,
    /// Units for the y-axis labels, in the order of --vars (comma-separated; `-` for none)
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub units: Vec<String>,
    /// Output figure: `.svg` or `.png`
    #[arg(long)]
    pub out: PathBuf,
}

/// One results file: its legend label, the time column and the requested columns.
struct Series {
    label: String,
    time: Vec<f64>,
    columns: Vec<Vec<f64>>,
}

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Runs `gmpc plot`: 0 on success, 1 for bad data (not a results file, unparsable value), 2
/// for usage (a `--vars` name that is not a column, `--units` of the wrong length, an `--out`
/// that is not `.svg` or `.png`) and IO.
pub fn run(args: &PlotArgs) -> ExitCode {
    let files: Vec<(String, PathBuf)> = args
        .files
        .iter()
        .map(|f| (file_label(f), f.clone()))
        .collect();
    let vars: Vec<String> = super::split_names(&args.vars)
        .into_iter()
        .map(String::from)
        .collect();
    match overlay(&files, &vars, &args.units, &args.out) {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(code)
        }
    }
}

/// The legend label of a file: its stem.
fn file_label(file: &Path) -> String {
    file.file_stem().map_or_else(
        || file.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

/// Draws `vars` (one panel each, y labels with `units` when given) of the (legend label,
/// results CSV) `files` into `out` (`.svg` or `.png`). `Err` carries the exit code (1 bad
/// data, 2 usage, e.g. a missing column, or IO) and the message.
pub fn overlay(
    files: &[(String, PathBuf)],
    vars: &[String],
    units: &[String],
    out: &Path,
) -> Result<(), (u8, String)> {
    if !units.is_empty() && units.len() != vars.len() {
        return Err((
            2,
            format!(
                "--units has {} entries, --vars has {}",
                units.len(),
                vars.len()
            ),
        ));
    }
    let mut series = Vec::with_capacity(files.len());
    for (label, file) in files {
        series.push(read(label, file, vars)?);
    }
    let result = match out.extension().and_then(|e| e.to_str()) {
        Some("svg") => draw(
            SVGBackend::new(out, size(vars.len())).into_drawing_area(),
            vars,
            units,
            &series,
        ),
        Some("png") => draw(
            BitMapBackend::new(out, size(vars.len())).into_drawing_area(),
            vars,
            units,
            &series,
        ),
        _ => Err("--out must end in .svg or .png".to_owned()),
    };
    result.map_err(|msg| (2, format!("{}: {msg}", out.display())))
}

fn size(panels: usize) -> (u32, u32) {
    (900, 60 + 280 * panels.max(1) as u32)
}

fn read(label: &str, file: &Path, vars: &[String]) -> Result<Series, (u8, String)> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| (2, format!("cannot read {}: {e}", file.display())))?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .ok_or((1, format!("{}: empty file", file.display())))?;
    let header = csv_fields(header).map_err(|e| (1, format!("{}: header: {e}", file.display())))?;
    if header.first().map(String::as_str) != Some("time") {
        return Err((
            1,
            format!("{}: the first column is not `time`", file.display()),
        ));
    }
    let mut index = Vec::with_capacity(vars.len());
    for v in vars {
        let k = header
            .iter()
            .position(|h| h == v)
            .ok_or((2, format!("{}: no column `{v}` (--vars)", file.display())))?;
        index.push(k);
    }
    let mut time = Vec::new();
    let mut columns = vec![Vec::new(); vars.len()];
    for (row, line) in lines.enumerate() {
        let cells = row_fields(line, header.len())
            .map_err(|e| (1, format!("{}: row {}: {e}", file.display(), row + 2)))?;
        let value = |k: usize| -> Result<f64, (u8, String)> {
            cells.get(k).and_then(|c| c.parse().ok()).ok_or((
                1,
                format!(
                    "{}: row {}: bad value in column {}",
                    file.display(),
                    row + 2,
                    k + 1
                ),
            ))
        };
        time.push(value(0)?);
        for (c, &k) in columns.iter_mut().zip(&index) {
            c.push(value(k)?);
        }
    }
    Ok(Series {
        label: label.to_owned(),
        time,
        columns,
    })
}

/// The fields of one data row, which must have as many as the header (`header` of them): a
/// ragged row is a truncated or hand-edited file, whose values would land in wrong columns.
fn row_fields(line: &str, header: usize) -> Result<Vec<String>, String> {
    let cells = csv_fields(line)?;
    if cells.len() != header {
        return Err(format!(
            "{} fields, but the header has {header}",
            cells.len()
        ));
    }
    Ok(cells)
}

/// The fields of one CSV line (RFC 4180: a field in double quotes may hold commas, and a
/// doubled quote stands for one), as the results writers quote the names of 2-D array
/// elements (`"G.n(1,2)"`).
fn csv_fields(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut chars = line.chars().peekable();
    loop {
        let mut field = String::new();
        if chars.peek() == Some(&'"') {
            chars.next();
            loop {
                match chars.next() {
                    Some('"') if chars.peek() == Some(&'"') => {
                        chars.next();
                        field.push('"');
                    }
                    Some('"') => break,
                    Some(c) => field.push(c),
                    None => return Err(format!("unclosed quote in field {}", fields.len() + 1)),
                }
            }
            if !matches!(chars.peek(), None | Some(',')) {
                return Err(format!(
                    "text after the quotes of field {}",
                    fields.len() + 1
                ));
            }
        } else {
            while let Some(&c) = chars.peek() {
                if c == ',' {
                    break;
                }
                field.push(c);
                chars.next();
            }
        }
        fields.push(field);
        if chars.next().is_none() {
            return Ok(fields);
        }
    }
}

/// (min, max) of the finite values, widened when flat so the axis has a span. `Err` when the
/// padded span is not a finite float (values near ±1.8e308): the axis would be infinite and
/// the tick layout would never end.
fn range(values: impl Iterator<Item = f64>) -> Result<(f64, f64), String> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return Ok((0.0, 1.0));
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1e-12)
    };
    let (a, b) = (lo - pad, hi + pad);
    if !(b - a).is_finite() {
        return Err(format!(
            "the values from {lo:e} to {hi:e} span more than a float axis can (about 1.8e308)"
        ));
    }
    Ok((a, b))
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    vars: &[String],
    units: &[String],
    series: &[Series],
) -> Result<(), String> {
    register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| "cannot load the font")?;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((vars.len(), 1));
    let (t0, t1) = range(series.iter().flat_map(|s| s.time.iter().copied()))
        .map_err(|e| format!("time: {e}"))?;
    for (p, (panel, var)) in panels.iter().zip(vars).enumerate() {
        let (y0, y1) = range(series.iter().flat_map(|s| s.columns[p].iter().copied()))
            .map_err(|e| format!("{var}: {e}"))?;
        let unit = units.get(p).map_or("-", String::as_str);
        let ylabel = if unit == "-" || unit.is_empty() {
            var.clone()
        } else {
            format!("{var} [{unit}]")
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(var, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(err)?;
        // Enough decimals to tell the ticks apart (a pressure held to 1e-6 bar needs 7).
        let digits = ((-(y1 - y0).log10()).ceil() as i64 + 2).clamp(0, 12) as usize;
        let ticks = move |v: &f64| format!("{v:.digits$}");
        chart
            .configure_mesh()
            .y_label_formatter(&ticks)
            .x_desc("time [s]")
            .y_desc(ylabel)
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        for (k, s) in series.iter().enumerate() {
            let color = Palette99::pick(k).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    s.time.iter().copied().zip(s.columns[p].iter().copied()),
                    color.stroke_width(2),
                ))
                .map_err(err)?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::csv_fields;

    #[test]
    fn csv_header_fields_follow_rfc_4180_quoting() {
        let fields = csv_fields(r#"time,"G.n(1,2)",x,"say ""hi""",,"""#).unwrap();
        assert_eq!(fields, ["time", "G.n(1,2)", "x", r#"say "hi""#, "", ""]);
        assert_eq!(csv_fields("time").unwrap(), ["time"]);
        assert!(csv_fields(r#"time,"a,b"#).unwrap_err().contains("unclosed"));
        assert!(
            csv_fields(r#"time,"a"b"#)
                .unwrap_err()
                .contains("after the quotes")
        );
    }
}
