//! Dulmage–Mendelsohn coarse decomposition of an equation system.
//!
//! Why: "the system is singular" is useless to a modeller; DM names the responsible equations and
//! variables. Given a maximum matching,
//! - the **over-determined** part is everything reachable from an unmatched equation by alternating
//!   paths (equation → any of its variables → that variable's matched equation): more equations than
//!   variables, so some equation is redundant or contradictory;
//! - the **under-determined** part is everything reachable from an unmatched variable (variable → any
//!   equation containing it → that equation's matched variable): more variables than equations, so
//!   some variable is not determined;
//! - the **well-determined** part is the rest, square with a perfect matching.
//!
//! The parts are unique (independent of which maximum matching is used). Over-determined equations
//! only contain over-determined variables, and under-determined variables only occur in
//! under-determined equations, which gives the block-triangular shape. König's theorem gives a
//! minimum vertex cover from the same reachability, used as a consistency check.

use super::idx::{EqIdx, VarIdx};
use super::incidence::Incidence;
use super::matching::Matching;

/// Which coarse DM part a vertex belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DmPart {
    /// More variables than equations.
    Under,
    /// Square, perfectly matched.
    Well,
    /// More equations than variables.
    Over,
}

/// The equations and variables of one DM part, ascending.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Part {
    /// Equations of the part.
    pub equations: Vec<EqIdx>,
    /// Variables of the part.
    pub variables: Vec<VarIdx>,
}

impl Part {
    /// Whether the part has no equations and no variables.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.equations.is_empty() && self.variables.is_empty()
    }
}

/// The coarse Dulmage–Mendelsohn decomposition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DmDecomposition {
    eq_part: Vec<DmPart>,
    var_part: Vec<DmPart>,
}

impl DmDecomposition {
    /// Decomposes `graph` using a maximum `matching` of it (from [`Matching::maximum`]).
    #[must_use]
    pub fn new(graph: &Incidence, matching: &Matching) -> Self {
        let mut eq_part = vec![DmPart::Well; graph.n_equations()];
        let mut var_part = vec![DmPart::Well; graph.n_variables()];
        let mut queue: Vec<u32> = Vec::new();

        // Over-determined: alternating reachability from unmatched equations.
        for eq in graph.equations() {
            if matching.var_of(eq).is_none() {
                eq_part[eq.index()] = DmPart::Over;
                queue.push(eq.raw());
            }
        }
        while let Some(e) = queue.pop() {
            for &var in graph.vars_of(EqIdx::new(e)) {
                if var_part[var.index()] == DmPart::Over {
                    continue;
                }
                var_part[var.index()] = DmPart::Over;
                if let Some(next) = matching.eq_of(var)
                    && eq_part[next.index()] != DmPart::Over
                {
                    eq_part[next.index()] = DmPart::Over;
                    queue.push(next.raw());
                }
            }
        }

        // Under-determined: alternating reachability from unmatched variables.
        for var in graph.variables() {
            if matching.eq_of(var).is_none() {
                debug_assert_ne!(var_part[var.index()], DmPart::Over, "matching not maximum");
                var_part[var.index()] = DmPart::Under;
                queue.push(var.raw());
            }
        }
        while let Some(v) = queue.pop() {
            for &eq in graph.eqs_of(VarIdx::new(v)) {
                if eq_part[eq.index()] == DmPart::Under {
                    continue;
                }
                debug_assert_ne!(eq_part[eq.index()], DmPart::Over, "matching not maximum");
                eq_part[eq.index()] = DmPart::Under;
                if let Some(next) = matching.var_of(eq)
                    && var_part[next.index()] != DmPart::Under
                {
                    var_part[next.index()] = DmPart::Under;
                    queue.push(next.raw());
                }
            }
        }
        Self { eq_part, var_part }
    }

    /// The part of `eq`.
    #[must_use]
    pub fn part_of_equation(&self, eq: EqIdx) -> DmPart {
        self.eq_part[eq.index()]
    }

    /// The part of `var`.
    #[must_use]
    pub fn part_of_variable(&self, var: VarIdx) -> DmPart {
        self.var_part[var.index()]
    }

    /// Equations and variables of one part, ascending.
    #[must_use]
    pub fn part(&self, which: DmPart) -> Part {
        Part {
            equations: (0..self.eq_part.len())
                .filter(|&e| self.eq_part[e] == which)
                .map(EqIdx::from_usize)
                .collect(),
            variables: (0..self.var_part.len())
                .filter(|&v| self.var_part[v] == which)
                .map(VarIdx::from_usize)
                .collect(),
        }
    }

    /// A minimum vertex cover by König's construction: equations outside the over-determined part
    /// plus the over-determined variables. Its size equals the maximum matching size.
    #[must_use]
    pub fn minimum_vertex_cover(&self) -> Part {
        Part {
            equations: (0..self.eq_part.len())
                .filter(|&e| self.eq_part[e] != DmPart::Over)
                .map(EqIdx::from_usize)
                .collect(),
            variables: (0..self.var_part.len())
                .filter(|&v| self.var_part[v] == DmPart::Over)
                .map(VarIdx::from_usize)
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eqs(raw: &[u32]) -> Vec<EqIdx> {
        raw.iter().map(|&e| EqIdx::new(e)).collect()
    }
    fn vars(raw: &[u32]) -> Vec<VarIdx> {
        raw.iter().map(|&v| VarIdx::new(v)).collect()
    }

    #[test]
    fn hand_made_decomposition() {
        // Layout: under part {e0: v0,v1} (2 vars, 1 eq);
        //         well part  {e1: v2, e2: v2 v3} ;
        //         over part  {e3: v4, e4: v4} (2 eqs, 1 var).
        let g = Incidence::from_raw_rows(5, &[&[0, 1], &[2], &[2, 3, 4], &[4], &[4]]).unwrap();
        let m = Matching::maximum(&g);
        assert_eq!(m.size(), 4);
        let dm = DmDecomposition::new(&g, &m);
        let under = dm.part(DmPart::Under);
        let well = dm.part(DmPart::Well);
        let over = dm.part(DmPart::Over);
        assert_eq!(under.equations, eqs(&[0]));
        assert_eq!(under.variables, vars(&[0, 1]));
        assert_eq!(well.equations, eqs(&[1, 2]));
        assert_eq!(well.variables, vars(&[2, 3]));
        assert_eq!(over.equations, eqs(&[3, 4]));
        assert_eq!(over.variables, vars(&[4]));
        let cover = dm.minimum_vertex_cover();
        assert_eq!(cover.equations.len() + cover.variables.len(), m.size());
    }

    #[test]
    fn square_nonsingular_is_all_well_determined() {
        let g = Incidence::from_raw_rows(2, &[&[0, 1], &[1]]).unwrap();
        let dm = DmDecomposition::new(&g, &Matching::maximum(&g));
        assert!(dm.part(DmPart::Over).is_empty());
        assert!(dm.part(DmPart::Under).is_empty());
        assert_eq!(dm.part(DmPart::Well).equations.len(), 2);
    }

    #[test]
    fn empty_equation_is_over_determined() {
        let g = Incidence::from_raw_rows(1, &[&[0], &[]]).unwrap();
        let dm = DmDecomposition::new(&g, &Matching::maximum(&g));
        assert_eq!(dm.part(DmPart::Over).equations, eqs(&[1]));
        assert!(dm.part(DmPart::Over).variables.is_empty());
        assert_eq!(dm.part_of_equation(EqIdx::new(0)), DmPart::Well);
    }
}
