//! `gmpc compile --emit STAGE FILE`: runs the pipeline up to a stage and prints that stage's
//! stable text dump. Stages are added here as the pipeline grows; today the front end's
//! canonical syntax tree (`ast`).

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
}

/// Arguments of `gmpc compile`.
#[derive(clap::Args)]
pub struct CompileArgs {
    /// What to print.
    #[arg(long, value_enum)]
    pub emit: Emit,
    /// The `.gpm` file.
    pub file: PathBuf,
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
    }
    ExitCode::SUCCESS
}
