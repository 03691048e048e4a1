//! `gmpc compile --emit STAGE FILE [--process NAME] [-v]`: runs the pipeline up to a stage and
//! prints that stage's stable text dump: the front end's canonical syntax tree (`ast`), the flat
//! model (`flat`), the classified DAE (`dae`), the incidence of the residuals in the unknowns
//! (`incidence`), the block lower-triangular order (`blt`) and the DAE a run integrates
//! (`hoisted`).
//!
//! `dae` is the DAE as lowered from the flat model: structural, no numerics, before index
//! reduction and before hoisting, so that it shows the model as written. Every run command
//! (`simulate`, `linearize`, `study`, `codegen`) then solves the parameter-only unknowns once
//! and fixes them (hoisting, `gmpc_runtime::hoist_for_run`); `hoisted` shows that DAE (index
//! reduced, each hoisted unknown's residual `z - value`), which takes the numerical solve of the
//! parameter-only blocks. `-v` says how many unknowns are hoisted ("hoisted N of M unknowns (K
//! parameter blocks)", on stderr; stages from `dae` on): for `hoisted` what the solve did, for
//! the structural stages the count of parameter-only unknowns a run would hoist (the same
//! count: hoisting solves exactly the parameter-only BLT blocks).

use super::check::load;
use crate::render::{self, Format};
use gmpc_compiler::flat::Procedure;
use gmpc_lang::SourceMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The stage whose output is printed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    /// The syntax tree, printed as canonical `.gpm` source.
    Ast,
    /// The flat model: scalar variables, parameters and equations with dotted names.
    Flat,
    /// The DAE as lowered: states, algebraic variables, inputs, parameters and residuals
    /// (before index reduction and hoisting).
    Dae,
    /// The incidence of each residual in the unknowns (x', z), matched unknowns starred.
    Incidence,
    /// The block lower-triangular order of the unknowns.
    Blt,
    /// The DAE a run integrates: index reduced, parameter-only unknowns solved and fixed.
    Hoisted,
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
    /// Say how many unknowns a run hoists (stderr; stages from `dae` on).
    #[arg(short, long)]
    pub verbose: bool,
}

/// What hoisting does to a DAE: `unknowns` of its `of` unknowns (states and algebraics) are
/// parameter-only, in `blocks` BLT blocks; `enabled` is false under
/// `HoistParameterEquations := FALSE` (then nothing is hoisted).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hoisting {
    pub unknowns: usize,
    pub of: usize,
    pub blocks: usize,
    pub enabled: bool,
}

impl std::fmt::Display for Hoisting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.enabled {
            write!(
                f,
                "hoisted {} of {} unknowns ({} parameter blocks)",
                self.unknowns, self.of, self.blocks
            )
        } else {
            write!(
                f,
                "hoisted 0 of {} unknowns ({} := FALSE; {} are parameter-only in {} blocks)",
                self.of,
                gmpc_runtime::HOIST_KEY,
                self.unknowns,
                self.blocks
            )
        }
    }
}

/// The wall time of the compile stages of a run command and what hoisting did.
#[derive(Clone, Copy, Debug)]
pub struct Compiled {
    /// Reading the files, parsing and compiling to the DAE.
    pub compile: Duration,
    /// Solving the parameter-only blocks and re-analysing the hoisted DAE.
    pub hoist: Duration,
    pub hoisting: Hoisting,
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
    if stage == Emit::Hoisted {
        return emit_hoisted(args, &lib);
    }
    let result = flatten::flatten(&lib, process).and_then(|mut flat| {
        let units = flatten::check_units(&mut flat);
        if units.iter().any(gmpc_lang::Diagnostic::is_error) {
            return Err(units);
        }
        if stage == Emit::Flat {
            return Ok((emit::flat(&flat, lib.sources()), units));
        }
        let (system, procedure, mut warnings) = dae::lower(flat)?;
        warnings.extend(units);
        if stage == Emit::Dae {
            if args.verbose {
                verbose_dae_hoisting(&system, &procedure);
            }
            return Ok((emit::dae(&system, lib.sources()), warnings));
        }
        let (system, analysis, notes) = dae::analyze_or_reduce(system)?;
        warnings.extend(notes);
        if args.verbose {
            eprintln!("{}", structural_hoisting(&system, &analysis, &procedure));
        }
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
        None => failure_code(&diagnostics, process),
    }
}

/// The exit code of a model that does not compile: 2 (usage) when the `--process` asked for is
/// not in the file, else 1 (the model's errors).
pub fn failure_code(diagnostics: &[gmpc_lang::Diagnostic], process: Option<&str>) -> ExitCode {
    let unknown_process = process.is_some()
        && diagnostics
            .iter()
            .any(|d| d.code == gmpc_compiler::resolve::codes::NO_PROCESS);
    ExitCode::from(if unknown_process { 2 } else { 1 })
}

/// `-v` for `--emit dae`: the lowered DAE is analysed (index reduction included) only to count
/// its parameter-only unknowns; a DAE that fails the analysis has no count (the later stages
/// report why).
fn verbose_dae_hoisting(system: &gmpc_compiler::dae::DaeSystem, procedure: &Procedure) {
    match gmpc_compiler::dae::analyze_or_reduce(system.clone()) {
        Ok((reduced, analysis, _)) => {
            eprintln!("{}", structural_hoisting(&reduced, &analysis, procedure));
        }
        Err(_) => {
            eprintln!("hoisting: not counted (the DAE does not pass the structural analysis)")
        }
    }
}

/// The parameter-only unknowns of `dae` (structure `analysis`) a run of `procedure` hoists,
/// counted without solving them.
fn structural_hoisting(
    dae: &gmpc_compiler::dae::DaeSystem,
    analysis: &gmpc_compiler::dae::Analysis,
    procedure: &Procedure,
) -> Hoisting {
    let blocks = gmpc_compiler::dae::parameter_blocks(dae, analysis);
    Hoisting {
        unknowns: blocks.n_unknowns(),
        of: dae.n_unknowns(),
        blocks: blocks.blocks.len(),
        // An invalid switch value is reported by the run commands.
        enabled: gmpc_runtime::hoisting_enabled(procedure).unwrap_or(true),
    }
}

/// `--emit hoisted`: compiles and hoists as a run does, then prints the DAE.
fn emit_hoisted(args: &CompileArgs, lib: &gmpc_compiler::Library) -> ExitCode {
    let emit = |diagnostics: &[gmpc_lang::Diagnostic]| {
        render::emit(lib.sources(), diagnostics, args.format).is_ok()
    };
    let compiled = match gmpc_compiler::compile(lib, args.process.as_deref()) {
        Ok(c) => c,
        Err(diagnostics) => {
            return if emit(&diagnostics) {
                failure_code(&diagnostics, args.process.as_deref())
            } else {
                ExitCode::from(2)
            };
        }
    };
    if !emit(&compiled.warnings) {
        return ExitCode::from(2);
    }
    match hoist(compiled) {
        Ok((compiled, hoisting)) => {
            if args.verbose {
                eprintln!("{hoisting}");
            }
            print!("{}", gmpc_compiler::emit::dae(&compiled.dae, lib.sources()));
            ExitCode::SUCCESS
        }
        Err(diagnostics) => {
            if emit(&diagnostics) {
                ExitCode::from(1)
            } else {
                ExitCode::from(2)
            }
        }
    }
}

/// The shared front of every command that runs a model: loads `file` with its `USE`d files,
/// compiles `process`, hoists its parameter-only equations ([`hoist_parameter_equations`]) and
/// renders the diagnostics (warnings included). `Err` is the exit code to return: 2 when the
/// file cannot be read or `process` is not in it, 1 when the model has errors.
pub fn compile_file(
    file: &std::path::Path,
    process: Option<&str>,
) -> Result<(gmpc_compiler::Library, gmpc_compiler::CompiledProcess), ExitCode> {
    compile_file_timed(file, process).map(|(lib, compiled, _)| (lib, compiled))
}

/// [`compile_file`] with the wall time of its stages and what hoisting did (`gmpc simulate -v`).
pub fn compile_file_timed(
    file: &std::path::Path,
    process: Option<&str>,
) -> Result<
    (
        gmpc_compiler::Library,
        gmpc_compiler::CompiledProcess,
        Compiled,
    ),
    ExitCode,
> {
    let started = Instant::now();
    let lib = load_library(file).map_err(|message| {
        eprintln!("error: {message}");
        ExitCode::from(2)
    })?;
    match gmpc_compiler::compile(&lib, process) {
        Ok(compiled) => {
            emit_human(&lib, &compiled.warnings);
            let compile = started.elapsed();
            let (compiled, hoisting) = hoist_with_report(&lib, compiled)?;
            let times = Compiled {
                compile,
                hoist: started.elapsed() - compile,
                hoisting,
            };
            Ok((lib, compiled, times))
        }
        Err(diagnostics) => {
            emit_human(&lib, &diagnostics);
            Err(failure_code(&diagnostics, process))
        }
    }
}

/// The DAE every run command integrates, linearises and controls: `compiled` with its
/// parameter-only equations solved once and fixed (`gmpc_runtime::hoist_for_run`), unless
/// `SOLUTIONPARAMETERS HoistParameterEquations := FALSE`. A failed solve is rendered as the
/// run's initialisation failure; `Err` is the exit code 1.
pub fn hoist_parameter_equations(
    lib: &gmpc_compiler::Library,
    compiled: gmpc_compiler::CompiledProcess,
) -> Result<gmpc_compiler::CompiledProcess, ExitCode> {
    hoist_with_report(lib, compiled).map(|(compiled, _)| compiled)
}

/// [`hoist_parameter_equations`] and what it did.
pub fn hoist_with_report(
    lib: &gmpc_compiler::Library,
    compiled: gmpc_compiler::CompiledProcess,
) -> Result<(gmpc_compiler::CompiledProcess, Hoisting), ExitCode> {
    hoist(compiled).map_err(|diagnostics| {
        emit_human(lib, &diagnostics);
        ExitCode::from(1)
    })
}

/// Hoisting as a run does it, or the diagnostics that stop the run.
fn hoist(
    mut compiled: gmpc_compiler::CompiledProcess,
) -> Result<(gmpc_compiler::CompiledProcess, Hoisting), Vec<gmpc_lang::Diagnostic>> {
    let of = compiled.dae.n_unknowns();
    let hoisted =
        gmpc_runtime::hoist_for_run(&compiled.dae, &compiled.structure, &compiled.procedure);
    let (dae, report) = match hoisted {
        Ok(Some(x)) => x,
        Ok(None) => {
            let mut off =
                structural_hoisting(&compiled.dae, &compiled.structure, &compiled.procedure);
            off.enabled = false;
            return Ok((compiled, off));
        }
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
            return Err(vec![d]);
        }
    };
    let hoisting = Hoisting {
        unknowns: report.unknowns,
        of,
        blocks: report.blocks,
        enabled: true,
    };
    if report.unknowns == 0 {
        return Ok((compiled, hoisting));
    }
    let structure = gmpc_compiler::dae::analyze(&dae)?;
    compiled.dae = dae;
    compiled.structure = structure;
    Ok((compiled, hoisting))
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
