//! Structural analysis: hand-made graphs with known answers, the pendulum (index 3), and property
//! tests on random graphs against independent reference computations.

use gmpc_compiler::structure::index::reduce_index;
use gmpc_compiler::structure::{
    DaeStructure, DaeStructureError, DmDecomposition, DmPart, EqIdx, Incidence, IndexError,
    Matching, VarIdx, analyze, block_triangular, check_index_one,
};
use proptest::prelude::*;

fn e(raw: u32) -> EqIdx {
    EqIdx::new(raw)
}
fn v(raw: u32) -> VarIdx {
    VarIdx::new(raw)
}
fn graph(n_vars: usize, rows: &[&[u32]]) -> Incidence {
    Incidence::from_raw_rows(n_vars, rows).unwrap()
}
fn pairs(raw: &[(u32, u32)]) -> Vec<(VarIdx, VarIdx)> {
    raw.iter().map(|&(a, b)| (v(a), v(b))).collect()
}

// ---------------------------------------------------------------------------------------------
// Pendulum in Cartesian coordinates.

/// Second-order form: x'' = λx, y'' = λy − g, x² + y² = L².
/// Columns: 0 x, 1 x', 2 x'', 3 y, 4 y', 5 y'', 6 λ.
fn pendulum_second_order() -> DaeStructure {
    let g = graph(7, &[&[2, 6, 0], &[5, 6, 3], &[0, 3]]);
    DaeStructure::new(g, &pairs(&[(0, 1), (1, 2), (3, 4), (4, 5)])).unwrap()
}

/// First-order form: x' = u, y' = v, u' = λx, v' = λy − g, x² + y² = L².
/// Columns: 0 x, 1 y, 2 u, 3 v, 4 λ, 5 x', 6 y', 7 u', 8 v'.
fn pendulum_first_order() -> DaeStructure {
    let g = graph(9, &[&[5, 2], &[6, 3], &[7, 4, 0], &[8, 4, 1], &[0, 1]]);
    DaeStructure::new(g, &pairs(&[(0, 5), (1, 6), (2, 7), (3, 8)])).unwrap()
}

#[test]
fn pendulum_is_not_index_one_and_the_length_constraint_is_named() {
    let err = check_index_one(&pendulum_second_order()).unwrap_err();
    match err {
        IndexError::HighIndex {
            constraint_equations,
            ..
        } => assert_eq!(constraint_equations, vec![e(2)]),
        other => panic!("expected HighIndex, got {other:?}"),
    }
    let err = check_index_one(&pendulum_first_order()).unwrap_err();
    assert!(
        matches!(err, IndexError::HighIndex { ref constraint_equations, .. } if constraint_equations == &[e(4)]),
        "{err:?}"
    );
}

#[test]
fn unknown_system_of_the_pendulum_names_the_constraint_as_overdetermined() {
    // What the flattener runs to report a singular (x', z) system: analyse the unknowns only.
    let (graph, columns) = pendulum_second_order().unknown_incidence();
    assert_eq!(columns, vec![v(2), v(5), v(6)], "x'', y'', λ");
    let report = analyze(&graph);
    assert!(!report.is_nonsingular());
    assert_eq!(report.overdetermined.equations, vec![e(2)]);
    assert!(report.overdetermined.variables.is_empty());
    assert_eq!(report.underdetermined.equations, vec![e(0), e(1)]);
    let free: Vec<VarIdx> = report
        .underdetermined
        .variables
        .iter()
        .map(|c| columns[c.index()])
        .collect();
    assert_eq!(free, vec![v(2), v(5), v(6)]);
}

#[test]
fn pendulum_second_order_constraint_differentiated_twice_one_dummy_per_level() {
    let dae = pendulum_second_order();
    let plan = reduce_index(&dae).unwrap();
    assert_eq!(plan.differentiations, vec![0, 0, 2]);
    assert_eq!(plan.max_differentiations() + 1, 3, "structural index 3");
    assert_eq!(plan.constraint_equations(), vec![e(2)]);
    // Equation 3 = d/dt e2, equation 4 = d/dt e3; no new variables (x'' and y'' exist already).
    assert_eq!(plan.new_equations, vec![e(2), e(3)]);
    assert!(plan.new_variables.is_empty());
    let aug = plan.augmented.incidence();
    assert_eq!(aug.vars_of(e(3)), &[v(0), v(1), v(3), v(4)]);
    assert_eq!(aug.vars_of(e(4)), &[v(0), v(1), v(2), v(3), v(4), v(5)]);
    // One dummy per level: a second derivative at level 1, its first derivative at level 2.
    assert_eq!(plan.dummy_levels.len(), 2);
    assert_eq!(plan.dummy_levels[0].len(), 1);
    assert_eq!(plan.dummy_levels[1].len(), 1);
    let top = plan.dummy_levels[0][0];
    assert!(top == v(2) || top == v(5), "dummy {top} must be x'' or y''");
    assert_eq!(
        plan.augmented.antiderivative(top),
        Some(plan.dummy_levels[1][0])
    );
    // Level 1 belongs to C'' (equation 4), level 2 to C' (equation 3).
    assert_eq!(plan.dummy_level_equations, vec![vec![e(4)], vec![e(3)]]);
    // Two states remain (one degree of freedom of a second-order system).
    assert_eq!(plan.states().len(), 2);
    assert_reduced_system_is_nonsingular(&plan);
}

#[test]
fn pendulum_first_order_reduction() {
    let plan = reduce_index(&pendulum_first_order()).unwrap();
    // The constraint twice, the velocity definitions once (to reach u', v' from x'', y'').
    assert_eq!(plan.differentiations, vec![1, 1, 0, 0, 2]);
    // x'' and y'' are new columns.
    assert_eq!(plan.new_variables.len(), 2);
    let mut antiderivatives: Vec<VarIdx> = plan.new_variables.clone();
    antiderivatives.sort_unstable();
    assert_eq!(antiderivatives, vec![v(5), v(6)]);
    // Level 1: the three differentiated equations (x'' = u', y'' = v', C''); level 2: C'.
    assert_eq!(
        plan.dummy_levels.iter().map(Vec::len).collect::<Vec<_>>(),
        vec![3, 1]
    );
    assert_eq!(plan.states().len(), 2);
    assert_reduced_system_is_nonsingular(&plan);
}

fn assert_reduced_system_is_nonsingular(plan: &gmpc_compiler::structure::IndexReduction) {
    let aug = plan.augmented.incidence();
    assert_eq!(
        plan.unknowns.len(),
        aug.n_equations(),
        "reduced system is square"
    );
    assert_eq!(plan.assignment.len(), aug.n_equations(), "perfect matching");
    let mut seen = vec![false; aug.n_variables()];
    for &(eq, var) in &plan.assignment {
        assert!(aug.contains(eq, var), "{eq} does not contain {var}");
        assert!(
            plan.unknowns.binary_search(&var).is_ok(),
            "{var} is not an unknown"
        );
        assert!(
            !std::mem::replace(&mut seen[var.index()], true),
            "{var} used twice"
        );
    }
}

#[test]
fn many_pendulums_reduce_independently() {
    // 200 uncoupled second-order pendulums: every constraint twice, 2 dummies each.
    let n = 200u32;
    let mut rows: Vec<Vec<u32>> = Vec::new();
    let mut ders = Vec::new();
    for p in 0..n {
        let b = 7 * p;
        rows.push(vec![b + 2, b + 6, b]);
        rows.push(vec![b + 5, b + 6, b + 3]);
        rows.push(vec![b, b + 3]);
        ders.extend([(b, b + 1), (b + 1, b + 2), (b + 3, b + 4), (b + 4, b + 5)]);
    }
    let refs: Vec<&[u32]> = rows.iter().map(Vec::as_slice).collect();
    let dae = DaeStructure::new(graph(7 * n as usize, &refs), &pairs(&ders)).unwrap();
    let plan = reduce_index(&dae).unwrap();
    for p in 0..n as usize {
        assert_eq!(&plan.differentiations[3 * p..3 * p + 3], &[0, 0, 2]);
    }
    assert_eq!(plan.dummy_derivatives().len(), 2 * n as usize);
    assert_reduced_system_is_nonsingular(&plan);
}

#[test]
fn hanging_rod_chain_has_coupled_constraints_each_differentiated_twice() {
    // n masses in the plane joined by rigid rods (the first rod to a fixed point): per mass
    // x_i'' = f(λ_i, λ_{i+1}, positions), y_i'' likewise, and rod i's length constraint.
    // Columns per mass: x, x', x'', y, y', y'', λ.
    let n = 50u32;
    let col = |i: u32, k: u32| 7 * i + k;
    let mut rows: Vec<Vec<u32>> = Vec::new();
    let mut ders = Vec::new();
    for i in 0..n {
        let mut ex = vec![col(i, 2), col(i, 6), col(i, 0)];
        let mut ey = vec![col(i, 5), col(i, 6), col(i, 3)];
        let mut rod = vec![col(i, 0), col(i, 3)];
        if i > 0 {
            ex.push(col(i - 1, 0));
            ey.push(col(i - 1, 3));
            rod.extend([col(i - 1, 0), col(i - 1, 3)]);
        }
        if i + 1 < n {
            ex.extend([col(i + 1, 6), col(i + 1, 0)]);
            ey.extend([col(i + 1, 6), col(i + 1, 3)]);
        }
        rows.extend([ex, ey, rod]);
        ders.extend([
            (col(i, 0), col(i, 1)),
            (col(i, 1), col(i, 2)),
            (col(i, 3), col(i, 4)),
            (col(i, 4), col(i, 5)),
        ]);
    }
    let refs: Vec<&[u32]> = rows.iter().map(Vec::as_slice).collect();
    let dae = DaeStructure::new(graph(7 * n as usize, &refs), &pairs(&ders)).unwrap();
    let plan = reduce_index(&dae).unwrap();
    for i in 0..n as usize {
        assert_eq!(
            &plan.differentiations[3 * i..3 * i + 3],
            &[0, 0, 2],
            "mass {i}"
        );
    }
    // One dummy per rod and level; n degrees of freedom remain, i.e. 2n states.
    assert_eq!(
        plan.dummy_levels.iter().map(Vec::len).collect::<Vec<_>>(),
        vec![n as usize, n as usize]
    );
    assert_eq!(plan.states().len(), 2 * n as usize);
    assert_reduced_system_is_nonsingular(&plan);
}

#[test]
fn index_one_system_is_left_alone() {
    // x' = -z ; z = x   (columns 0 x, 1 x', 2 z)
    let dae = DaeStructure::new(graph(3, &[&[1, 2], &[2, 0]]), &pairs(&[(0, 1)])).unwrap();
    assert_eq!(check_index_one(&dae), Ok(()));
    let plan = reduce_index(&dae).unwrap();
    assert_eq!(plan.differentiations, vec![0, 0]);
    assert!(plan.dummy_levels.is_empty());
    assert_eq!(plan.states(), vec![v(0)]);
    assert_eq!(plan.unknowns, vec![v(1), v(2)]);
}

#[test]
fn structurally_singular_dae_is_reported_not_differentiated_forever() {
    // x' = f(x), g(x) = 0 and z appears nowhere: no differentiation can determine z.
    // Columns 0 x, 1 x', 2 z.
    let dae = DaeStructure::new(graph(3, &[&[1, 0], &[0]]), &pairs(&[(0, 1)])).unwrap();
    let err = reduce_index(&dae).unwrap_err();
    let IndexError::StructurallySingular {
        overdetermined,
        underdetermined,
    } = err
    else {
        panic!("expected StructurallySingular, got {err:?}");
    };
    assert_eq!(overdetermined.equations, vec![e(0), e(1)]);
    assert_eq!(
        overdetermined.variables,
        vec![v(1)],
        "reported as the unknown x'"
    );
    assert_eq!(underdetermined.variables, vec![v(2)]);
    assert!(matches!(
        check_index_one(&dae),
        Err(IndexError::StructurallySingular { .. })
    ));
}

#[test]
fn bad_derivative_relations_are_errors() {
    let g = || graph(3, &[&[0, 1, 2]]);
    assert_eq!(
        DaeStructure::new(g(), &pairs(&[(0, 1), (1, 0)])).unwrap_err(),
        DaeStructureError::Cycle { var: v(0) }
    );
    assert_eq!(
        DaeStructure::new(g(), &pairs(&[(0, 1), (0, 2)])).unwrap_err(),
        DaeStructureError::Duplicate { var: v(0) }
    );
    assert_eq!(
        DaeStructure::new(g(), &pairs(&[(0, 2), (1, 2)])).unwrap_err(),
        DaeStructureError::Duplicate { var: v(2) }
    );
    assert_eq!(
        DaeStructure::new(g(), &pairs(&[(0, 7)])).unwrap_err(),
        DaeStructureError::VariableOutOfRange { var: v(7) }
    );
}

// ---------------------------------------------------------------------------------------------
// Large graphs: no recursion anywhere.

#[test]
fn hundred_thousand_equation_cycle_is_one_block_without_stack_overflow() {
    // e_i: {v_i, v_{i+1 mod n}}: a single cycle, one SCC of size n; the greedy start leaves the
    // last equation for one augmenting path of length n.
    let n = 100_000u32;
    let g = Incidence::from_equations(n as usize, (0..n).map(|i| [v((i + 1) % n), v(i)])).unwrap();
    let report = analyze(&g);
    assert!(report.is_nonsingular());
    assert_eq!(report.blocks.len(), 1);
    assert_eq!(report.blocks.largest_block(), n as usize);
}

#[test]
fn hundred_thousand_equation_chain_is_n_scalar_blocks_in_order() {
    // e_0: {v_0}; e_i: {v_{i-1}, v_i}: strictly lower triangular dependencies.
    let n = 100_000u32;
    let g = Incidence::from_equations(
        n as usize,
        (0..n).map(|i| {
            if i == 0 {
                vec![v(0)]
            } else {
                vec![v(i - 1), v(i)]
            }
        }),
    )
    .unwrap();
    let report = analyze(&g);
    assert_eq!(report.blocks.len(), n as usize);
    for (k, block) in report.blocks.iter().enumerate() {
        assert_eq!(block.equations, &[e(k as u32)]);
        assert_eq!(block.variables, &[v(k as u32)]);
    }
}

// ---------------------------------------------------------------------------------------------
// Property tests against independent references.

/// Kuhn's simple augmenting-path algorithm (recursive; fine for tiny graphs).
fn reference_matching_size(rows: &[Vec<u32>], n_vars: usize) -> usize {
    fn try_eq(
        eq: usize,
        rows: &[Vec<u32>],
        seen: &mut [bool],
        owner: &mut [Option<usize>],
    ) -> bool {
        for &var in &rows[eq] {
            let var = var as usize;
            if seen[var] {
                continue;
            }
            seen[var] = true;
            if owner[var].is_none_or(|other| try_eq(other, rows, seen, owner)) {
                owner[var] = Some(eq);
                return true;
            }
        }
        false
    }
    let mut owner = vec![None; n_vars];
    (0..rows.len())
        .filter(|&eq| try_eq(eq, rows, &mut vec![false; n_vars], &mut owner))
        .count()
}

fn random_graph(max_eqs: usize, max_vars: usize) -> impl Strategy<Value = (usize, Vec<Vec<u32>>)> {
    (1..=max_vars, 0..=max_eqs).prop_flat_map(|(n_vars, n_eqs)| {
        let row = prop::collection::vec(0..n_vars as u32, 0..=3.min(n_vars));
        (Just(n_vars), prop::collection::vec(row, n_eqs))
    })
}

fn build(n_vars: usize, rows: &[Vec<u32>]) -> Incidence {
    Incidence::from_equations(n_vars, rows.iter().map(|r| r.iter().map(|&x| v(x)))).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn matching_is_valid_and_maximum((n_vars, rows) in random_graph(9, 9)) {
        let g = build(n_vars, &rows);
        let m = Matching::maximum(&g);
        let mut used = vec![false; n_vars];
        for (eq, var) in m.pairs() {
            prop_assert!(g.contains(eq, var));
            prop_assert!(!used[var.index()]);
            used[var.index()] = true;
            prop_assert_eq!(m.eq_of(var), Some(eq));
        }
        prop_assert_eq!(m.size(), reference_matching_size(&rows, n_vars));
    }

    #[test]
    fn dm_parts_are_consistent((n_vars, rows) in random_graph(9, 9)) {
        let g = build(n_vars, &rows);
        let m = Matching::maximum(&g);
        let dm = DmDecomposition::new(&g, &m);
        // König: the cover touches every edge and has the size of the maximum matching.
        let cover = dm.minimum_vertex_cover();
        prop_assert_eq!(cover.equations.len() + cover.variables.len(), m.size());
        for eq in g.equations() {
            for &var in g.vars_of(eq) {
                prop_assert!(cover.equations.contains(&eq) || cover.variables.contains(&var));
                // Block-triangular shape of the coarse decomposition.
                if dm.part_of_equation(eq) == DmPart::Over {
                    prop_assert_eq!(dm.part_of_variable(var), DmPart::Over);
                }
                if dm.part_of_variable(var) == DmPart::Under {
                    prop_assert_eq!(dm.part_of_equation(eq), DmPart::Under);
                }
            }
        }
        // Part sizes: the surplus of each part is exactly its unmatched vertices, and matched
        // pairs never cross parts.
        let over = dm.part(DmPart::Over);
        let under = dm.part(DmPart::Under);
        let well = dm.part(DmPart::Well);
        prop_assert_eq!(over.equations.len(), over.variables.len() + m.unmatched_equations().len());
        prop_assert_eq!(under.variables.len(), under.equations.len() + m.unmatched_variables().len());
        prop_assert_eq!(well.equations.len(), well.variables.len());
        for (eq, var) in m.pairs() {
            prop_assert_eq!(dm.part_of_equation(eq), dm.part_of_variable(var));
        }
        // Uniqueness: the parts do not depend on the maximum matching (reverse the equation order).
        let reversed: Vec<Vec<u32>> = rows.iter().rev().cloned().collect();
        let g2 = build(n_vars, &reversed);
        let dm2 = DmDecomposition::new(&g2, &Matching::maximum(&g2));
        let n_eqs = rows.len() as u32;
        for eq in g.equations() {
            prop_assert_eq!(dm.part_of_equation(eq), dm2.part_of_equation(e(n_eqs - 1 - eq.raw())));
        }
        for var in g.variables() {
            prop_assert_eq!(dm.part_of_variable(var), dm2.part_of_variable(var));
        }
    }

    #[test]
    fn blt_blocks_are_sccs_in_topological_order(
        (n, extra) in (1usize..=12).prop_flat_map(|n| (Just(n), prop::collection::vec((0..n as u32, 0..n as u32), 0..=2 * n)))
    ) {
        // A square graph with a diagonal (so a perfect matching exists) plus random extra edges.
        let mut rows: Vec<Vec<u32>> = (0..n as u32).map(|i| vec![i]).collect();
        for &(eq, var) in &extra {
            rows[eq as usize].push(var);
        }
        let g = build(n, &rows);
        let m = Matching::maximum(&g);
        prop_assert!(m.is_perfect());
        let order = block_triangular(&g, &m, |_| true);
        let mut block_of = vec![usize::MAX; n];
        for (b, block) in order.iter().enumerate() {
            for (&eq, &var) in block.equations.iter().zip(block.variables) {
                prop_assert_eq!(block_of[eq.index()], usize::MAX, "equation in two blocks");
                block_of[eq.index()] = b;
                prop_assert_eq!(m.var_of(eq), Some(var));
            }
        }
        prop_assert!(block_of.iter().all(|&b| b != usize::MAX));
        // Dependencies point to the same or an earlier block.
        let depends = |eq: usize| g.vars_of(e(eq as u32)).iter().map(|&var| m.eq_of(var).unwrap().index()).collect::<Vec<_>>();
        for eq in 0..n {
            for dep in depends(eq) {
                prop_assert!(block_of[dep] <= block_of[eq]);
            }
        }
        // Each block is strongly connected (reachability inside the block, both directions).
        for block in order.iter() {
            let members: Vec<usize> = block.equations.iter().map(|x| x.index()).collect();
            let reach = |forward: bool| {
                let mut seen = vec![false; n];
                let mut stack = vec![members[0]];
                seen[members[0]] = true;
                while let Some(x) = stack.pop() {
                    for &y in &members {
                        let edge = if forward { depends(x).contains(&y) } else { depends(y).contains(&x) };
                        if edge && !seen[y] {
                            seen[y] = true;
                            stack.push(y);
                        }
                    }
                }
                members.iter().all(|&y| seen[y])
            };
            prop_assert!(reach(true) && reach(false));
        }
    }

    #[test]
    fn reduced_index_systems_are_square_and_nonsingular(
        (n_vars, rows, ders) in (2usize..=6).prop_flat_map(|n| {
            let row = prop::collection::vec(0..2 * n as u32, 1..=3);
            (Just(n), prop::collection::vec(row, n..=n), prop::collection::vec(prop::bool::ANY, n))
        })
    ) {
        // n base variables; variable i optionally has a derivative column (numbered after the
        // base variables). A row entry c >= n means "the derivative of c - n" when it exists.
        let mut derivative_column = vec![None; n_vars];
        let mut next = n_vars as u32;
        for (i, _) in ders.iter().enumerate().filter(|&(_, &d)| d) {
            derivative_column[i] = Some(next);
            next += 1;
        }
        let derivatives: Vec<(VarIdx, VarIdx)> = derivative_column
            .iter()
            .enumerate()
            .filter_map(|(i, d)| d.map(|d| (v(i as u32), v(d))))
            .collect();
        let rows: Vec<Vec<u32>> = rows
            .iter()
            .map(|r| {
                r.iter()
                    .map(|&c| match c as usize {
                        c if c < n_vars => c as u32,
                        c => derivative_column[c - n_vars].unwrap_or((c - n_vars) as u32),
                    })
                    .collect()
            })
            .collect();
        let dae = DaeStructure::new(build(next as usize, &rows), &derivatives).unwrap();
        prop_assert_eq!(dae.unknowns().len(), rows.len());
        match reduce_index(&dae) {
            Ok(plan) => {
                let aug = plan.augmented.incidence();
                prop_assert_eq!(plan.assignment.len(), aug.n_equations());
                for &(eq, var) in &plan.assignment {
                    prop_assert!(aug.contains(eq, var));
                }
                prop_assert_eq!(plan.unknowns.len(), aug.n_equations());
                let index_one = check_index_one(&dae).is_ok();
                prop_assert_eq!(index_one, plan.max_differentiations() == 0);
            }
            Err(IndexError::StructurallySingular { .. }) => {
                let also_singular =
                    matches!(check_index_one(&dae), Err(IndexError::StructurallySingular { .. }));
                prop_assert!(also_singular);
            }
            Err(other) => prop_assert!(false, "unexpected failure {other:?}"),
        }
    }
}
