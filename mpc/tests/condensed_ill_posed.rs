//! The condensed active set on QPs whose working set pins the moves of an open-loop unstable
//! model: a soft-bounded QP of the CSTR (`examples/cstr.gpm` at SAMPLE 0.1 min, Euler, horizon
//! 40, control horizon 8; the linearisation at T ≈ 360 K grows by 1.455 per sample), whose
//! optimum has every free move at its rate bound and the predicted runaway of the 32 blocked
//! stages in the cost (2.5e11). The last rate bound to enter is independent of the active ones,
//! but its null-space part in the H⁻¹ metric is 3e-7 of the whole (the one free direction
//! drives the runaway), below the relative dependence test; with no constraint to drop, the
//! solver used to report the QP infeasible — a soft-bounded QP, feasible by construction
//! (clarabel: optimal). It must be solved, in either basis, to clarabel's moves and cost.

mod condensed_common;
mod reference;

use condensed_common::{FORMS, in_form};
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};
use reference::{clarabel, rel_err};

/// Sample 114 of that loop (`gmpc simulate --dump-qp 114`): T 39.96 K below its soft upper
/// bound, |ΔTc| ≤ 1 K per sample.
const CSTR_PINNED_RUNAWAY: &str = r#"{"Ad":[[0.6991657792900312,-0.004963533089375808],[42.01552734518176,1.729191022881968]],"Bd":[[0.0],[0.20920502092050208]],"Cd":[[0.0,1.0]],"Wdu":[[0.1]],"Wy":[[1.0]],"control_horizon":8,"dr":[-5.0434506805037245],"du_max":[1.0],"du_min":[-1.0],"e":[-0.010149420451877798,-0.11970505197243997],"horizon":40,"soft":{"l1":[1000.0],"quadratic":[1.0]},"u_max":[59.262733397521345],"u_min":[-40.737266602478655],"u_prev":[0.0],"x0":[0.0,0.0],"y_max":[39.956549319496276],"y_min":[null]}"#;

fn problem() -> MpcProblem {
    gmpc_mpc::file::parse_problem(CSTR_PINNED_RUNAWAY).unwrap()
}

#[test]
fn a_soft_qp_with_pinned_moves_of_a_runaway_is_solved_not_infeasible() {
    for form in FORMS {
        let p = problem();
        let reference = clarabel(&p);
        // clarabel: optimal, its slack at interior-point noise (7.5e-7 K against a 40 K margin).
        assert!(matches!(
            reference.status,
            SolveStatus::Solved | SolveStatus::Relaxed
        ));
        assert!(reference.info.output_violation < 1e-5);
        for (what, stabilise_above) in [
            ("default", in_form(form).stabilise_above),
            ("open-loop basis", f64::INFINITY),
            ("pre-stabilised basis", 0.0),
        ] {
            let settings = Settings {
                stabilise_above,
                ..in_form(form)
            };
            let mut solver = CondensedSolver::new(&p, settings).unwrap();
            let ours = solver.solve(&p).clone();
            assert_eq!(ours.status, SolveStatus::Solved, "{what}");
            assert_eq!(
                ours.info.output_violation, 0.0,
                "{what}: the T bound is inactive"
            );
            let err = rel_err(&ours.du, &reference.du);
            assert!(err <= 1e-6, "{what}: relative move error {err:e}");
            // Every free move at the rate bound +1 K, the blocked ones zero.
            for (t, du) in ours.du.iter().enumerate() {
                let expected = if t < 8 { 1.0 } else { 0.0 };
                assert!((du - expected).abs() <= 1e-9, "{what}: ΔU_{t} = {du}");
            }
            let cost = (ours.objective - reference.objective).abs() / reference.objective;
            assert!(
                cost <= 1e-9,
                "{what}: cost {:e} vs {:e}",
                ours.objective,
                reference.objective
            );
            // All 80 variables fixed: 40 slack bounds, 8 rate bounds, 32 blocked moves.
            assert_eq!(solver.active_set().working_set_size(), 80, "{what}");
        }
    }
}

/// The same QP warm-started from its own optimum (the next sample of a loop whose state did
/// not move), and after a reset: the same answer, so a warm start is not what decides it.
#[test]
fn the_warm_start_from_that_optimum_gives_the_same_answer() {
    for form in FORMS {
        let p = problem();
        let mut solver = CondensedSolver::new(&p, in_form(form)).unwrap();
        let first = solver.solve(&p).clone();
        let warm = solver.solve(&p).clone();
        solver.reset_warm_start();
        let cold = solver.solve(&p).clone();
        for s in [&first, &warm, &cold] {
            assert_eq!(s.status, SolveStatus::Solved);
            assert!(rel_err(&s.du, &first.du) <= 1e-12);
        }
    }
}

/// Sample 142 of the same loop, 0.6 min later: the reactor igniting (T 2.7 K above the target
/// and rising by 5.4 K per sample, growth 1.94 per sample); holding the input after the eight
/// free moves predicts a runaway of 1e9 K (cost 3e20). Meaningless in double precision:
/// clarabel reports it infeasible, ours a numerical error in both bases.
const CSTR_IGNITING: &str = r#"{"Ad":[[0.7290368679518544,-0.005956666680308129],[35.76634561676685,1.9369595565498177]],"Bd":[[0.0],[0.20920502092050208]],"Cd":[[0.0,1.0]],"Wdu":[[0.1]],"Wy":[[1.0]],"control_horizon":8,"dr":[-2.673466417933696],"du_max":[1.0],"du_min":[-1.0],"e":[-0.03803093507834143,5.4265549144113745],"horizon":40,"soft":{"l1":[1000.0],"quadratic":[1.0]},"u_max":[49.80976488815878],"u_min":[-50.19023511184122],"u_prev":[0.0],"x0":[0.0,0.0],"y_max":[42.326533582066304],"y_min":[null]}"#;

/// After a numerical error the solver applies its last successful plan shifted by a stage
/// (here: keep cooling at the rate limit), not the meaningless iterate; a second failure shifts
/// once more; without a plan (fresh solver, or after a reset) the projected iterate stays.
#[test]
fn after_a_numerical_error_the_last_plan_is_followed_one_stage_on() {
    for form in FORMS {
        let igniting = gmpc_mpc::file::parse_problem(CSTR_IGNITING).unwrap();
        let fresh = CondensedSolver::new(&igniting, in_form(form))
            .unwrap()
            .solve(&igniting)
            .clone();
        assert_eq!(fresh.status, SolveStatus::NumericalError);
        assert_ne!(clarabel(&igniting).status, SolveStatus::Solved);

        // The plan of the earlier sample, mirrored: cool at the rate limit for 8 samples.
        let mut earlier = problem();
        earlier.dr = vec![5.0434506805037245];
        earlier.e = earlier.e.iter().map(|v| -v).collect();
        earlier.y_max = vec![f64::INFINITY];
        earlier.y_min = vec![-39.956549319496276];
        let mut solver = CondensedSolver::new(&earlier, in_form(form)).unwrap();
        let plan = solver.solve(&earlier).clone();
        assert_eq!(plan.status, SolveStatus::Solved);
        assert!(plan.du[..8].iter().all(|&d| (d + 1.0).abs() <= 1e-9));

        let first = solver.solve(&igniting).clone();
        assert_eq!(first.status, SolveStatus::NumericalError);
        let mut expected = plan.du[1..].to_vec();
        expected.push(0.0);
        assert_close_in_bounds(&first.du, &expected, "one stage on");
        let second = solver.solve(&igniting).clone();
        assert_eq!(second.status, SolveStatus::NumericalError);
        let mut expected2 = expected[1..].to_vec();
        expected2.push(0.0);
        assert_close_in_bounds(&second.du, &expected2, "two stages on");
        // The applied move keeps cooling (−1 K), where the fresh solver holds or guesses.
        assert!((second.du[0] + 1.0).abs() <= 1e-9);
        solver.reset_warm_start();
        let reset = solver.solve(&igniting).clone();
        assert_eq!(reset.du, fresh.du, "no plan after a reset");
    }
}

/// `du` equals `expected` to 1e-9 (the plan projected into |ΔU| ≤ 1) and keeps |ΔU| ≤ 1 exactly.
fn assert_close_in_bounds(du: &[f64], expected: &[f64], what: &str) {
    for (t, (a, b)) in du.iter().zip(expected).enumerate() {
        assert!((a - b).abs() <= 1e-9, "{what}: ΔU_{t} = {a} vs {b}");
        assert!(a.abs() <= 1.0, "{what}: ΔU_{t} = {a}");
    }
}
