//! Block lower-triangular (BLT) order of a matched square system by Tarjan's SCC algorithm.
//!
//! Why: solving a large system as a sequence of small blocks (most of them scalar) is what makes
//! initialisation and tearing tractable. With a perfect matching, equation `e` *depends on*
//! equation `f` when `e` contains the variable matched to `f`; the strongly connected components of
//! that graph are the irreducible blocks, and Tarjan's algorithm emits every component after all
//! components it depends on, i.e. directly in evaluation order. The search is iterative (explicit
//! call stack) and visits roots and edges in ascending index order, so the order is deterministic.

use super::idx::{BlockIdx, EqIdx, NONE, VarIdx};
use super::incidence::Incidence;
use super::matching::Matching;

/// Blocks in evaluation order, stored flat: block `b` owns `equations[start[b]..start[b+1]]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BlockOrder {
    equations: Vec<EqIdx>,
    variables: Vec<VarIdx>,
    start: Vec<u32>,
}

/// One block: its equations (ascending) and, position by position, their matched variables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Block<'a> {
    /// The block's equations, ascending.
    pub equations: &'a [EqIdx],
    /// `variables[i]` is the variable matched to `equations[i]`.
    pub variables: &'a [VarIdx],
}

impl Block<'_> {
    /// Number of equations (= variables) in the block.
    #[must_use]
    pub fn len(&self) -> usize {
        self.equations.len()
    }

    /// Whether the block is empty (never true for a block of a [`BlockOrder`]).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.equations.is_empty()
    }
}

impl BlockOrder {
    /// Number of blocks.
    #[must_use]
    pub fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// Whether there are no blocks.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Block `b`.
    #[must_use]
    pub fn block(&self, b: BlockIdx) -> Block<'_> {
        let (begin, end) = (
            self.start[b.index()] as usize,
            self.start[b.index() + 1] as usize,
        );
        Block {
            equations: &self.equations[begin..end],
            variables: &self.variables[begin..end],
        }
    }

    /// Blocks in evaluation order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = Block<'_>> + '_ {
        (0..self.len()).map(|b| self.block(BlockIdx::from_usize(b)))
    }

    /// Size of the largest block (0 if there are none).
    #[must_use]
    pub fn largest_block(&self) -> usize {
        self.start
            .windows(2)
            .map(|w| (w[1] - w[0]) as usize)
            .max()
            .unwrap_or(0)
    }
}

/// BLT order of the matched equations selected by `include` (e.g. the well-determined DM part).
///
/// A dependency through a variable whose matched equation is not included (or that is unmatched)
/// is ignored: such variables are treated as known inputs of the selected subsystem.
#[must_use]
pub fn block_triangular(
    graph: &Incidence,
    matching: &Matching,
    include: impl Fn(EqIdx) -> bool,
) -> BlockOrder {
    let n = graph.n_equations();
    let selected: Vec<bool> = graph
        .equations()
        .map(|e| include(e) && matching.var_of(e).is_some())
        .collect();
    let mut tarjan = Tarjan::new(n);
    let mut order = BlockOrder {
        equations: Vec::with_capacity(n),
        variables: Vec::with_capacity(n),
        start: vec![0],
    };
    for root in 0..n {
        if selected[root] && tarjan.index[root] == NONE {
            tarjan.run(graph, matching, &selected, root as u32, &mut order);
        }
    }
    order
}

/// Tarjan's algorithm with an explicit call stack of (equation, next edge position).
struct Tarjan {
    index: Vec<u32>,
    lowlink: Vec<u32>,
    on_stack: Vec<bool>,
    scc_stack: Vec<u32>,
    call_stack: Vec<(u32, u32)>,
    next_index: u32,
}

impl Tarjan {
    fn new(n: usize) -> Self {
        Self {
            index: vec![NONE; n],
            lowlink: vec![0; n],
            on_stack: vec![false; n],
            scc_stack: Vec::new(),
            call_stack: Vec::new(),
            next_index: 0,
        }
    }

    fn visit(&mut self, e: u32) {
        let i = e as usize;
        self.index[i] = self.next_index;
        self.lowlink[i] = self.next_index;
        self.next_index += 1;
        self.scc_stack.push(e);
        self.on_stack[i] = true;
        self.call_stack.push((e, 0));
    }

    fn run(
        &mut self,
        graph: &Incidence,
        matching: &Matching,
        selected: &[bool],
        root: u32,
        order: &mut BlockOrder,
    ) {
        self.visit(root);
        while let Some(&(e, pos)) = self.call_stack.last() {
            let vars = graph.vars_of(EqIdx::new(e));
            if let Some(&var) = vars.get(pos as usize) {
                if let Some(top) = self.call_stack.last_mut() {
                    top.1 += 1;
                }
                let Some(dep) = matching.eq_of(var) else {
                    continue;
                };
                let d = dep.index();
                if !selected[d] || dep.raw() == e {
                    continue;
                }
                if self.index[d] == NONE {
                    self.visit(dep.raw());
                } else if self.on_stack[d] {
                    let low = &mut self.lowlink[e as usize];
                    *low = (*low).min(self.index[d]);
                }
                continue;
            }
            self.call_stack.pop();
            let i = e as usize;
            if let Some(&(parent, _)) = self.call_stack.last() {
                let child_low = self.lowlink[i];
                let low = &mut self.lowlink[parent as usize];
                *low = (*low).min(child_low);
            }
            if self.lowlink[i] == self.index[i] {
                self.emit_component(e, matching, order);
            }
        }
    }

    fn emit_component(&mut self, root: u32, matching: &Matching, order: &mut BlockOrder) {
        let begin = order.equations.len();
        loop {
            let member = self
                .scc_stack
                .pop()
                .expect("invariant: the SCC root is on the Tarjan stack");
            self.on_stack[member as usize] = false;
            order.equations.push(EqIdx::new(member));
            if member == root {
                break;
            }
        }
        order.equations[begin..].sort_unstable();
        for k in begin..order.equations.len() {
            let var = matching
                .var_of(order.equations[k])
                .expect("invariant: BLT equations are matched");
            order.variables.push(var);
        }
        order
            .start
            .push(u32::try_from(order.equations.len()).expect("invariant: graph sizes fit in u32"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw_blocks(order: &BlockOrder) -> Vec<Vec<u32>> {
        order
            .iter()
            .map(|b| b.equations.iter().map(|e| e.raw()).collect())
            .collect()
    }

    #[test]
    fn lower_triangular_chain_gives_scalar_blocks_in_dependency_order() {
        // e0: v0 ; e1: v0 v1 ; e2: v1 v2  -> solve e0, then e1, then e2.
        let g = Incidence::from_raw_rows(3, &[&[0], &[0, 1], &[1, 2]]).unwrap();
        let m = Matching::maximum(&g);
        let order = block_triangular(&g, &m, |_| true);
        assert_eq!(raw_blocks(&order), vec![vec![0], vec![1], vec![2]]);
        assert_eq!(order.block(BlockIdx::new(2)).variables, &[VarIdx::new(2)]);
    }

    #[test]
    fn algebraic_loop_is_one_block() {
        // e0: v2 v0 ; e1: v0 v1 ; e2: v1 v2 (a 3-cycle), e3: v3 v2 depends on the loop.
        let g = Incidence::from_raw_rows(4, &[&[0, 2], &[0, 1], &[1, 2], &[2, 3]]).unwrap();
        let m = Matching::maximum(&g);
        let order = block_triangular(&g, &m, |_| true);
        assert_eq!(raw_blocks(&order), vec![vec![0, 1, 2], vec![3]]);
        assert_eq!(order.largest_block(), 3);
    }

    #[test]
    fn excluded_equations_are_known_inputs() {
        let g = Incidence::from_raw_rows(2, &[&[0, 1], &[0, 1]]).unwrap();
        let m = Matching::maximum(&g);
        let order = block_triangular(&g, &m, |e| e.raw() == 1);
        assert_eq!(raw_blocks(&order), vec![vec![1]]);
    }
}
