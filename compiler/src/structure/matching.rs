//! Hopcroft–Karp maximum bipartite matching of equations to variables.
//!
//! Why Hopcroft–Karp: O(E·√V) worst case, and on the sparse, nearly-banded graphs of process models
//! the greedy start already matches most equations, so the phases are few. Both the breadth-first
//! layering and the depth-first augmentation are iterative with explicit stacks (no recursion), and
//! every choice is "lowest index first", so the matching is deterministic.

use super::idx::{EqIdx, NONE, VarIdx};
use super::incidence::Incidence;

/// A matching between equations and variables (each matched at most once).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Matching {
    eq_to_var: Vec<u32>,
    var_to_eq: Vec<u32>,
    size: usize,
}

impl Matching {
    /// A maximum-cardinality matching of `graph` (Hopcroft–Karp, greedy start).
    #[must_use]
    pub fn maximum(graph: &Incidence) -> Self {
        let mut matching = Self::greedy(graph);
        HopcroftKarp::new(graph).augment_to_maximum(graph, &mut matching);
        matching
    }

    fn empty(graph: &Incidence) -> Self {
        Self {
            eq_to_var: vec![NONE; graph.n_equations()],
            var_to_eq: vec![NONE; graph.n_variables()],
            size: 0,
        }
    }

    fn greedy(graph: &Incidence) -> Self {
        let mut matching = Self::empty(graph);
        for eq in graph.equations() {
            if let Some(&var) = graph
                .vars_of(eq)
                .iter()
                .find(|v| matching.var_to_eq[v.index()] == NONE)
            {
                matching.set(eq, var);
            }
        }
        matching
    }

    fn set(&mut self, eq: EqIdx, var: VarIdx) {
        if self.eq_to_var[eq.index()] == NONE {
            self.size += 1;
        }
        self.eq_to_var[eq.index()] = var.raw();
        self.var_to_eq[var.index()] = eq.raw();
    }

    /// The variable matched to `eq`, if any.
    #[must_use]
    pub fn var_of(&self, eq: EqIdx) -> Option<VarIdx> {
        let raw = self.eq_to_var[eq.index()];
        (raw != NONE).then(|| VarIdx::new(raw))
    }

    /// The equation matched to `var`, if any.
    #[must_use]
    pub fn eq_of(&self, var: VarIdx) -> Option<EqIdx> {
        let raw = self.var_to_eq[var.index()];
        (raw != NONE).then(|| EqIdx::new(raw))
    }

    /// Number of matched pairs (the structural rank when the matching is maximum).
    #[must_use]
    pub fn size(&self) -> usize {
        self.size
    }

    /// Whether every equation and every variable is matched.
    #[must_use]
    pub fn is_perfect(&self) -> bool {
        self.size == self.eq_to_var.len() && self.size == self.var_to_eq.len()
    }

    /// Matched pairs in equation order.
    pub fn pairs(&self) -> impl Iterator<Item = (EqIdx, VarIdx)> + '_ {
        self.eq_to_var
            .iter()
            .enumerate()
            .filter(|&(_, &v)| v != NONE)
            .map(|(e, &v)| (EqIdx::from_usize(e), VarIdx::new(v)))
    }

    /// Equations without a partner, ascending.
    #[must_use]
    pub fn unmatched_equations(&self) -> Vec<EqIdx> {
        unmatched(&self.eq_to_var).map(EqIdx::from_usize).collect()
    }

    /// Variables without a partner, ascending.
    #[must_use]
    pub fn unmatched_variables(&self) -> Vec<VarIdx> {
        unmatched(&self.var_to_eq).map(VarIdx::from_usize).collect()
    }
}

fn unmatched(partner: &[u32]) -> impl Iterator<Item = usize> + '_ {
    partner
        .iter()
        .enumerate()
        .filter(|&(_, &p)| p == NONE)
        .map(|(i, _)| i)
}

/// Work arrays of Hopcroft–Karp, allocated once per call.
struct HopcroftKarp {
    layer: Vec<u32>,
    queue: Vec<u32>,
    next_edge: Vec<u32>,
    stack: Vec<u32>,
    via: Vec<u32>,
}

const UNREACHED: u32 = u32::MAX;

impl HopcroftKarp {
    fn new(graph: &Incidence) -> Self {
        let n = graph.n_equations();
        Self {
            layer: vec![UNREACHED; n],
            queue: Vec::with_capacity(n),
            next_edge: vec![0; n],
            stack: Vec::new(),
            via: Vec::new(),
        }
    }

    fn augment_to_maximum(&mut self, graph: &Incidence, matching: &mut Matching) {
        while self.build_layers(graph, matching) {
            let mut augmented = false;
            for e in 0..graph.n_equations() {
                if matching.eq_to_var[e] == NONE && self.augment_from(graph, matching, e) {
                    augmented = true;
                }
            }
            if !augmented {
                break;
            }
        }
    }

    /// Breadth-first layering from all free equations; true if some free variable is reachable.
    fn build_layers(&mut self, graph: &Incidence, matching: &Matching) -> bool {
        self.queue.clear();
        for (e, &partner) in matching.eq_to_var.iter().enumerate() {
            if partner == NONE {
                self.layer[e] = 0;
                self.queue.push(e as u32);
            } else {
                self.layer[e] = UNREACHED;
            }
        }
        let mut found_free = false;
        let mut head = 0;
        while head < self.queue.len() {
            let e = self.queue[head] as usize;
            head += 1;
            for var in graph.vars_of(EqIdx::from_usize(e)) {
                let next = matching.var_to_eq[var.index()];
                if next == NONE {
                    found_free = true;
                } else if self.layer[next as usize] == UNREACHED {
                    self.layer[next as usize] = self.layer[e] + 1;
                    self.queue.push(next);
                }
            }
        }
        for e in 0..graph.n_equations() {
            self.next_edge[e] = 0;
        }
        found_free
    }

    /// Iterative layered depth-first search for one augmenting path from the free equation `root`.
    fn augment_from(&mut self, graph: &Incidence, matching: &mut Matching, root: usize) -> bool {
        self.stack.clear();
        self.via.clear();
        self.stack.push(root as u32);
        while let Some(&top) = self.stack.last() {
            let e = top as usize;
            let row = graph.vars_of(EqIdx::from_usize(e));
            let pos = self.next_edge[e] as usize;
            if pos == row.len() {
                self.layer[e] = UNREACHED;
                self.stack.pop();
                self.via.pop();
                continue;
            }
            self.next_edge[e] += 1;
            let var = row[pos];
            let next = matching.var_to_eq[var.index()];
            if next == NONE {
                self.via.push(var.raw());
                for (&eq, &v) in self.stack.iter().zip(&self.via) {
                    matching.set(EqIdx::new(eq), VarIdx::new(v));
                }
                return true;
            }
            if self.layer[next as usize] == self.layer[e].wrapping_add(1) {
                self.via.push(var.raw());
                self.stack.push(next);
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn graph(n_vars: usize, rows: &[&[u32]]) -> Incidence {
        Incidence::from_raw_rows(n_vars, rows).unwrap()
    }

    #[test]
    fn greedy_miss_is_repaired_by_augmentation() {
        // Greedy matches e0-v0, then e1 (only v0) is stuck until e0 moves to v1.
        let g = graph(2, &[&[0, 1], &[0]]);
        let m = Matching::maximum(&g);
        assert!(m.is_perfect());
        assert_eq!(m.var_of(EqIdx::new(1)), Some(VarIdx::new(0)));
        assert_eq!(m.var_of(EqIdx::new(0)), Some(VarIdx::new(1)));
    }

    #[test]
    fn long_augmenting_chain() {
        // e_i: {v_i, v_{i+1}} for i < n-1, and e_{n-1}: {v_0}. Greedy matches e_i–v_i; e_{n-1}
        // needs one augmenting path through the whole chain.
        let n = 2000u32;
        let mut rows: Vec<Vec<u32>> = (0..n - 1).map(|i| vec![i, i + 1]).collect();
        rows.push(vec![0]);
        let refs: Vec<&[u32]> = rows.iter().map(Vec::as_slice).collect();
        let m = Matching::maximum(&graph(n as usize, &refs));
        assert!(m.is_perfect());
    }

    #[test]
    fn rectangular_and_deficient() {
        // Three equations over one variable: rank 1.
        let g = graph(2, &[&[0], &[0], &[0]]);
        let m = Matching::maximum(&g);
        assert_eq!(m.size(), 1);
        assert_eq!(m.unmatched_equations(), vec![EqIdx::new(1), EqIdx::new(2)]);
        assert_eq!(m.unmatched_variables(), vec![VarIdx::new(1)]);
    }
}
