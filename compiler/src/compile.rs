//! The compiler's public entry point: a [`Library`] and a PROCESS name → a [`CompiledProcess`]
//! (the checked DAE, its structure and the resolved operating procedure), or every diagnostic.
//!
//! Pipeline: parse diagnostics of the library → [`flatten`](crate::flatten::flatten) (`E1xx`) →
//! [`check_units`](crate::flatten::check_units) (`E130`, `E131`) →
//! [`dae::lower`] (classification, `E205`, `E206`, `E210` warnings) →
//! [`dae::analyze_or_reduce`] (`E201`–`E204`; a high-index DAE is reduced to index 1 when
//! possible, with an `E207` warning).
//! A stage runs only when the earlier ones produced no error, so diagnostics are never cascades.

use crate::dae::{self, Analysis, DaeSystem};
use crate::flat::Procedure;
use crate::library::Library;
use gmpc_lang::Diagnostic;

/// A PROCESS compiled to an index-1 DAE with everything later stages need.
#[derive(Clone, Debug)]
pub struct CompiledProcess {
    /// The DAE `F(x', x, z, u, p, t) = 0` (lean).
    pub dae: DaeSystem,
    /// Incidence, matching, Dulmage–Mendelsohn parts and BLT order of `dae`.
    pub structure: Analysis,
    /// SOLUTIONPARAMETERS, CONTROLLERs and SCHEDULE, resolved to flat variable ids.
    pub procedure: Procedure,
    /// Warnings (e.g. `E210` local balance).
    pub warnings: Vec<Diagnostic>,
}

/// Compiles PROCESS `process` of `library` (the last PROCESS when `None`).
///
/// # Errors
/// All diagnostics (errors and warnings) of the first stage that found an error.
pub fn compile(
    library: &Library,
    process: Option<&str>,
) -> Result<CompiledProcess, Vec<Diagnostic>> {
    let parse = library.parse_diagnostics();
    if parse.iter().any(Diagnostic::is_error) {
        return Err(parse.to_vec());
    }
    let mut warnings: Vec<Diagnostic> = parse.to_vec();
    let mut flat = crate::flatten::flatten(library, process)?;
    let unit_diags = crate::flatten::check_units(&mut flat);
    if unit_diags.iter().any(Diagnostic::is_error) {
        return Err(unit_diags);
    }
    warnings.extend(unit_diags);
    let (dae, procedure, balance) = dae::lower(flat)?;
    warnings.extend(balance);
    match dae::analyze_or_reduce(dae) {
        Ok((dae, structure, notes)) => {
            if let Err(mut errors) = dae::analyze_branches(&dae) {
                errors.extend(warnings);
                return Err(errors);
            }
            warnings.extend(notes);
            Ok(CompiledProcess {
                dae,
                structure,
                procedure,
                warnings,
            })
        }
        Err(mut errors) => {
            errors.extend(warnings);
            Err(errors)
        }
    }
}
