//! `gmpc compile --emit STAGE FILE [--process NAME]`: runs the pipeline up to a stage and prints
//! that stage's stable text dump: the front end's canonical syntax tree (`ast`), the flat model
//! (`flat`), the classified DAE (`dae`), the incidence of the residuals in the unknowns
//! (`incidence`) and the block lower-triangular order (`blt`).

use super::check::load;
use crate::render::{self, Format};
use gmpc_lang::SourceMap;
use std::path::PathBuf;
use std::process::ExitCode;

/// The stage whose output is printed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    /// The syntax tree, printed as canonical `.gpm` source.
    Ast,
    /// The flat model: scalar variables, parameters and equations with dotted names.
    Flat,
    /// The DAE: states, algebraic variables, inputs, parameters and residuals.
    Dae,
    /// The incidence of each residual in the unknowns (x', z), matched unknowns starred.
    Incidence,
    /// The block lower-triangular order of the unknowns.
    Blt,
}

/// Arguments of `gmpc compile`.
#[derive(clap::Args)]
pub struct CompileArgs {
    /// What to print.
    #[arg(long, value_enum)]
    pub emit: Emit,
    /// The `.gpm` file.
    pub file: PathBuf,
    /// The PROCESS to compile (default: the last one in the file).
    #[arg(long)]
    pub process: Option<String>,
    /// How to print diagnostics.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    pub format: Format,
}

/// Runs `gmpc compile`.
pub fn run(args: &CompileArgs) -> ExitCode {
    let mut map = SourceMap::new();
    let loaded = match load(&mut map, &args.file) {
        Ok(loaded) => loaded,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::from(2);
        }
    };
    let diagnostics = &loaded.parsed.diagnostics;
    if let Err(e) = render::emit(&map, diagnostics, args.format) {
        eprintln!("error: cannot write diagnostics: {e}");
        return ExitCode::from(2);
    }
    if loaded.parsed.has_errors() {
        return ExitCode::from(1);
    }
    match args.emit {
        Emit::Ast => print!("{}", gmpc_lang::print::print(&loaded.parsed.ast)),
        stage => return emit_compiled(args, stage),
    }
    ExitCode::SUCCESS
}

/// Runs the compiler up to `stage` and prints its dump, or the diagnostics of the failing stage.
fn emit_compiled(args: &CompileArgs, stage: Emit) -> ExitCode {
    use gmpc_compiler::{dae, emit, flatten};
    let lib = match load_library(&args.file) {
        Ok(lib) => lib,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::from(2);
        }
    };
    let process = args.process.as_deref();
    let result = flatten::flatten(&lib, process).and_then(|mut flat| {
        let units = flatten::check_units(&mut flat);
        if units.iter().any(gmpc_lang::Diagnostic::is_error) {
            return Err(units);
        }
        if stage == Emit::Flat {
            return Ok((emit::flat(&flat, lib.sources()), units));
        }
        let (system, _, mut warnings) = dae::lower(flat)?;
        warnings.extend(units);
        if stage == Emit::Dae {
            return Ok((emit::dae(&system, lib.sources()), warnings));
        }
        let (system, analysis, notes) = dae::analyze_or_reduce(system)?;
        warnings.extend(notes);
        let text = if stage == Emit::Incidence {
            emit::incidence(&system, &analysis)
        } else {
            emit::blt(&system, &analysis)
        };
        Ok((text, warnings))
    });
    let (text, diagnostics) = match result {
        Ok((text, warnings)) => (Some(text), warnings),
        Err(errors) => (None, errors),
    };
    if let Err(e) = render::emit(lib.sources(), &diagnostics, args.format) {
        eprintln!("error: cannot write diagnostics: {e}");
        return ExitCode::from(2);
    }
    match text {
        Some(text) => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        None => ExitCode::from(1),
    }
}

/// The shared front of every command that runs a model: loads `file` with its `USE`d files,
/// compiles `process`, and renders the diagnostics (warnings included). `Err` is the exit code
/// to return: 2 when the file cannot be read, 1 when the model has errors.
pub fn compile_file(
    file: &std::path::Path,
    process: Option<&str>,
) -> Result<(gmpc_compiler::Library, gmpc_compiler::CompiledProcess), ExitCode> {
    let lib = load_library(file).map_err(|message| {
        eprintln!("error: {message}");
        ExitCode::from(2)
    })?;
    match gmpc_compiler::compile(&lib, process) {
        Ok(compiled) => {
            emit_human(&lib, &compiled.warnings);
            let compiled = hoist_parameter_equations(&lib, compiled)?;
            Ok((lib, compiled))
        }
        Err(diagnostics) => {
            emit_human(&lib, &diagnostics);
            Err(ExitCode::from(1))
        }
    }
}

/// The DAE every run command integrates, linearises and controls: `compiled` with its
/// parameter-only equations solved once and fixed (`gmpc_runtime::hoist_for_run`), unless
/// `SOLUTIONPARAMETERS HoistParameterEquations := FALSE`. A failed solve is rendered as the
/// run's initialisation failure; `Err` is the exit code 1.
pub fn hoist_parameter_equations(
    lib: &gmpc_compiler::Library,
    mut compiled: gmpc_compiler::CompiledProcess,
) -> Result<gmpc_compiler::CompiledProcess, ExitCode> {
    let hoisted =
        gmpc_runtime::hoist_for_run(&compiled.dae, &compiled.structure, &compiled.procedure);
    let dae = match hoisted {
        Ok(Some((dae, _))) => dae,
        Ok(None) => return Ok(compiled),
        Err(e) => {
            let d = super::simulate::run_diagnostic(&e, compiled.dae.span);
            let d = match e {
                gmpc_runtime::RunError::Simulation { .. } => d.with_hint(format!(
                    "these unknowns depend on parameters only and are solved once before the \
                     run; `{} := FALSE` in SOLUTIONPARAMETERS solves them with the rest",
                    gmpc_runtime::HOIST_KEY
                )),
                _ => d,
            };
            emit_human(lib, &[d]);
            return Err(ExitCode::from(1));
        }
    };
    match gmpc_compiler::dae::analyze(&dae) {
        Ok(structure) => {
            compiled.dae = dae;
            compiled.structure = structure;
            Ok(compiled)
        }
        Err(diagnostics) => {
            emit_human(lib, &diagnostics);
            Err(ExitCode::from(1))
        }
    }
}

/// Renders `diagnostics` of `lib`'s sources for a person, on stderr.
pub fn emit_human(lib: &gmpc_compiler::Library, diagnostics: &[gmpc_lang::Diagnostic]) {
    if let Err(e) = render::emit(lib.sources(), diagnostics, Format::Human) {
        eprintln!("error: cannot write diagnostics: {e}");
    }
}

/// Reads `path` and, transitively, every file it `USE`s (relative to the importing file) into a
/// compiler [`Library`](gmpc_compiler::Library). A USEd file that cannot be read is left out;
/// the compiler then reports it (`E100`).
pub fn load_library(path: &std::path::Path) -> Result<gmpc_compiler::Library, String> {
    let read = |p: &std::path::Path| {
        std::fs::read(p)
            .map(|b| String::from_utf8_lossy(&b).into_owned())
            .map_err(|e| format!("cannot read {}: {e}", p.display()))
    };
    let mut lib = gmpc_compiler::Library::new();
    lib.add(path.display().to_string(), read(path)?);
    let mut tried: Vec<String> = Vec::new();
    loop {
        let missing: Vec<(gmpc_lang::FileId, String)> = lib
            .missing_uses()
            .into_iter()
            .filter(|(_, u)| !tried.contains(u))
            .collect();
        if missing.is_empty() {
            return Ok(lib);
        }
        for (from, used) in missing {
            tried.push(used.clone());
            let importer = std::path::PathBuf::from(&lib.sources().get(from).name);
            let dir = importer.parent().unwrap_or(std::path::Path::new("."));
            let candidate = dir.join(&used);
            if let Ok(text) = read(&candidate) {
                lib.add(candidate.display().to_string(), text);
            }
        }
    }
}
