//! [`StructuralReport`]: the structural verdict on a system, in indices only.
//!
//! Why a separate summary: the flattening stage maps indices to variable names and source spans,
//! and needs one value that says whether the system is square and structurally nonsingular, and if
//! not, exactly which equations and variables are over- or under-determined.

use super::blt::{BlockOrder, block_triangular};
use super::dm::{DmDecomposition, DmPart, Part};
use super::idx::{EqIdx, VarIdx};
use super::incidence::Incidence;
use super::matching::Matching;

/// Result of [`analyze`]: matching, DM parts and the BLT order of the well-determined part.
#[derive(Debug, Clone)]
pub struct StructuralReport {
    /// Number of equations analysed.
    pub n_equations: usize,
    /// Number of unknowns analysed.
    pub n_variables: usize,
    /// Size of a maximum matching.
    pub structural_rank: usize,
    /// Equations left unmatched by the (deterministic) maximum matching.
    pub unmatched_equations: Vec<EqIdx>,
    /// Variables left unmatched by the maximum matching.
    pub unmatched_variables: Vec<VarIdx>,
    /// Over-determined DM part (more equations than variables); empty when fine.
    pub overdetermined: Part,
    /// Under-determined DM part (more variables than equations); empty when fine.
    pub underdetermined: Part,
    /// Well-determined DM part (square, perfectly matched).
    pub well_determined: Part,
    /// The maximum matching used.
    pub matching: Matching,
    /// BLT order of the well-determined part, in evaluation order.
    pub blocks: BlockOrder,
}

impl StructuralReport {
    /// Whether the system is square and structurally nonsingular.
    #[must_use]
    pub fn is_nonsingular(&self) -> bool {
        self.overdetermined.is_empty() && self.underdetermined.is_empty()
    }
}

/// Maximum matching, Dulmage–Mendelsohn decomposition and BLT order of `graph`.
#[must_use]
pub fn analyze(graph: &Incidence) -> StructuralReport {
    let matching = Matching::maximum(graph);
    let dm = DmDecomposition::new(graph, &matching);
    let blocks = block_triangular(graph, &matching, |e| dm.part_of_equation(e) == DmPart::Well);
    StructuralReport {
        n_equations: graph.n_equations(),
        n_variables: graph.n_variables(),
        structural_rank: matching.size(),
        unmatched_equations: matching.unmatched_equations(),
        unmatched_variables: matching.unmatched_variables(),
        overdetermined: dm.part(DmPart::Over),
        underdetermined: dm.part(DmPart::Under),
        well_determined: dm.part(DmPart::Well),
        matching,
        blocks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overdetermined_system_names_the_redundant_equations() {
        // Two equations both only in v1, v0 determined by e0.
        let g = Incidence::from_raw_rows(2, &[&[0], &[1], &[1]]).unwrap();
        let report = analyze(&g);
        assert!(!report.is_nonsingular());
        assert_eq!(report.structural_rank, 2);
        assert_eq!(
            report.overdetermined.equations,
            vec![EqIdx::new(1), EqIdx::new(2)]
        );
        assert_eq!(report.overdetermined.variables, vec![VarIdx::new(1)]);
        assert_eq!(report.well_determined.equations, vec![EqIdx::new(0)]);
        assert_eq!(report.blocks.len(), 1);
    }

    #[test]
    fn underdetermined_system_names_the_free_variables() {
        let g = Incidence::from_raw_rows(3, &[&[0, 1], &[2]]).unwrap();
        let report = analyze(&g);
        assert_eq!(report.underdetermined.equations, vec![EqIdx::new(0)]);
        assert_eq!(
            report.underdetermined.variables,
            vec![VarIdx::new(0), VarIdx::new(1)]
        );
        assert_eq!(report.unmatched_variables.len(), 1);
        assert!(report.overdetermined.is_empty());
    }
}
