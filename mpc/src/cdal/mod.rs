//! CDAL: coordinate descent inside an accelerated augmented Lagrangian (Wu & Bemporad), the
//! sparse, construction-free, matrix-free QP path of `mpc.md` §2.2.
//!
//! The dynamics stay equalities `r_k = s_{k+1} − Ã s_k − B̃ v_k − ẽ = 0` (stage form in
//! `stage.rs`); every other constraint is a box on one coordinate. The outer loop is the method
//! of multipliers on those equalities with a Nesterov extrapolation of the multipliers and
//! adaptive restart; the inner loop minimises the augmented Lagrangian by exact coordinate
//! minimisation in reverse cyclic order (stages N…1, states then inputs, each in reverse), with
//! the residuals r updated incrementally. No matrix is built or factorised; the only data are
//! the model matrices, and a sweep costs O(N·(ns² + ns·nu)).
//!
//! **Stopping** (all in unscaled units): `pres = max_k ‖E⁻¹ r_k‖∞ ≤ eps_primal` and
//! `dres = ‖Δz‖∞ ≤ eps_dual` over the last outer iteration, and then — because on
//! ill-conditioned problems a small step is not convergence — the KKT certificate of §2.3
//! check 2: with `γ = ∇J(z) + Gᵀλ`, the projected gradient (γ_i where z_i is strictly inside
//! its box, its infeasible sign at a bound) must be ≤ `eps_dual` in every coordinate. If the
//! certificate fails, iterations continue and the certificate is retried after
//! `kkt_interval` more iterations. After `max_iter` outer iterations the status is
//! `MaxIterations`, with the iterate of smallest `pres + dres` seen.
//!
//! **Infeasibility**: for an infeasible QP the multipliers grow without bound along the
//! minimum-violation residual. Every 10 iterations (while `pres > eps_primal`) the multiplier
//! step `y = λ − λ_prev` is tested as a Farkas certificate: `min_{z ∈ box} yᵀ(G z − h) > 0`
//! with `Gᵀy ≈ 0` on unbounded coordinates (as OSQP does).
//!
//! **Output**: the move sequence is read from the input coordinates v and made feasible for the
//! input bounds exactly (each move clipped into its Δu box intersected with the room the u
//! bounds leave), so the applied input always respects its bounds, even at `MaxIterations`.
//!
//! **Warm start**: the previous primal and dual solution (kept unscaled), shifted one stage
//! (the last stage repeated), moved by the offset s_0 − (previous prediction of s_1) and
//! clipped into the new bounds; the residuals are recomputed from scratch at the start of every
//! solve. The offset is why: a successive-linearisation controller poses every QP in deviation
//! variables of the current point (s_0 = 0, δu_{−1} = 0), so the previous prediction is
//! expressed about the previous point; without the offset the shifted iterate carries the whole
//! step of the last sample as dynamics residual at stage 1 (`examples/cstr_mpc.gpm`: median
//! sweeps 12 365 → 6 904). With absolute coordinates and a plant that follows the model the
//! offset is ≈ 0 (the AFTI-16 and mass–spring loops are unchanged to the sweep).
//!
//! **Move blocking** (`problem.control_horizon = Some(Nc)`): the inputs v_k, k ≥ Nc, are
//! coordinates fixed at 0 (box [0, 0], `StageData::input_box`); the sweeps, the KKT test and
//! the dynamics moves skip them, the Farkas test sees their zero box, and the returned moves
//! after Nc are exactly 0. The state u_k keeps following u_{k−1} + v_{k−1} = u_{Nc−1}.
//!
//! **Soft output bounds** (`problem.soft`): the slack of a softened output is eliminated
//! (`stage.rs`, `StageData::soft_l1`), so its output coordinate keeps a closed-form update, now
//! piecewise quadratic with an ℓ1 kink at each bound; the KKT test uses the penalty's
//! subdifferential and the Farkas test treats a soft box as no bound. A solved iterate whose
//! outputs leave their box by more than `RELAXED_TOLERANCE` is `Relaxed`
//! (`info.output_violation` = the largest distance).
//!
//! `solve` allocates nothing: the workspace is built once by [`Cdal::new`] (or
//! [`Cdal::new_stage`] for a [`StageProblem`] given directly in stage form).
//!
//! **Preconditioner** (`stage.rs`): E_j = √(‖Ā_{:,j}‖₂² + β·Q_jj), β = `cost_weight`.
//! Exact coordinate minimisation is invariant under diagonal scaling, so E acts only as a
//! per-row penalty ρ·E_i² on the dynamics rows; the β·Q_jj part puts a larger penalty on the
//! rows of the cost-weighted (output) coordinates, whose multipliers are the slow dual mode at
//! a uniform penalty.
//!
//! **Automatic penalty** (`Settings::auto_rho`, on by default): ρ = 5 × the data's penalty
//! scale √(λ_min·λ_max) of the per-coordinate ratios cost curvature / penalty curvature
//! (Q̃_jj/(1 + a_j) for a weighted state, R_jj/b_j for an input; `StageData::penalty_scale`),
//! recomputed at every solve. Why: a fixed ρ had to be picked per plant — on the CSTR's
//! successive linearisation any ρ ≥ 0.3 stalls in the open-loop-unstable samples (where the
//! scaled C_A weight drops to 0.011), while AFTI-16 and the mass–spring chains want ρ ≈ 1.
//! The automatic ρ follows the model (CSTR 0.30 at the start → 0.015 in the unstable region;
//! AFTI-16 ≈ 0.6; mass–spring ≈ 0.7; harness mass–spring 3.2) and the CSTR, AFTI-16 and
//! mass–spring loops converge with the defaults, at up to 1.4× the sweeps of a hand-tuned ρ
//! (BENCHMARKS.md, "CDAL automatic penalty"). Not covered: the ignition step of
//! `examples/cstr_mpc.gpm`'s SL-MPC (t = 1.0–1.6 min), where CDAL still hits its iteration
//! limit on 8 of 180 QPs and reports 2 infeasible with the stall guard (both stages) and the
//! warm-start offset (77 and 2 before; the loop rejoins the active set's to 1e-3 K from t = 2.7),
//! and its linear MPC, 81 of 180 at the limit (see the stall guard below): there the
//! linearisation grows ×2 per sample, the optimal multipliers of the early stages are ≈ 2^N
//! times those of the last, and the multiplier iteration cannot build them up in 20 000 steps
//! (two of those QPs are reported infeasible by clarabel as well). It is a continuous function
//! of the model and the weights only — for a fixed model a constant, which the generated C
//! takes as its `RHO`.
//!
//! **Stall guard** (`Settings::stall_window`, default 1 000): one exact coordinate sweep per
//! multiplier step is the direct multi-block extension of ADMM, which need not converge (Chen,
//! He, Ye & Yuan 2016), and on some linearisations of `examples/cstr_mpc.gpm` it does not: the
//! linear iteration has a growing mode and settles into a bounded cycle at a dynamics residual
//! ≈ 0.4 however long it runs (`mpc/tests/cdal.rs`, sample 50). A symmetric Gauss–Seidel sweep
//! (the reverse sweep followed by its mirror) is, away from the bounds, the exact minimisation
//! of the augmented Lagrangian plus the proximal term ½‖z − z_old‖²_{L D⁻¹ Lᵀ} (a positive
//! semidefinite metric; Li, Sun & Toh's sGS decomposition), i.e. a proximal method of
//! multipliers, which converges. It costs two sweeps and on
//! AFTI-16 and the mass–spring chains takes about as many outer iterations as the cyclic sweep
//! (2.1–2.6× the sweeps), so it is only the fallback: once `pres + dres` has not halved for
//! `stall_window` outer iterations, every later sweep of the solve is symmetric and the
//! Nesterov sequence (or the Anderson memory) restarts. The AFTI-16 T = 10/20 and mass–spring
//! loops never reach the window (their residual halves every ≈ 200 iterations); at T = 50 it
//! fires on the slow solves (p95 sweeps −42 %, median +42 %); on the CSTR run, with the
//! warm-start offset, the QPs at the iteration limit drop 77 → 11 (BENCHMARKS.md, "CDAL on the
//! CSTR ignition step").
//!
//! **Second stage of the guard** (`Settings::stall_penalty`, default 100): at every further
//! `stall_window` iterations without halving once the sweeps are symmetric, ρ × 100 if the
//! dynamics residual is above 10× the KKT residual (then the multiplier step restarts). Why:
//! the automatic ρ is one number per model, but on `examples/cstr_mpc.gpm`'s linear MPC (one
//! unstable model, eigenvalue 1.14, the plant up to 100 K away from it) the QPs whose moves and
//! u bound are active over most of the horizon want ≈ 100× that ρ (QP 30 cold: pres 0.31 after
//! 20 000 iterations at ρ = 0.2, solved in 10 000 at ρ = 100) while the small ones solve at the
//! automatic ρ and not at 100. It only acts on a solve already 2 000 iterations without
//! progress, so the AFTI-16, mass–spring and §2.3 CSTR loops are unchanged to the sweep
//! (`cdal_scan`); the example's replayed QPs at the iteration limit drop 143 → 83 (linear MPC)
//! and 13 → 10 (SL-MPC). Raising and lowering by residual balancing was measured and not
//! kept (factor 30: AFTI-16 T = 50 then leaves 6 of 100 unsolved; BENCHMARKS.md, "CDAL on the
//! CSTR's linear MPC").
//!
//! **Dynamics-consistent moves** (`dynamics_moves`, off by default): after the sweeps, one
//! pass over the inputs moving v_{k,j} together with the states it drives (the impulse
//! response Ã^m b̃_j, precomputed per load: N·nv·ns numbers, no factorisation), so no dynamics
//! residual changes and the exact step only sees J and the boxes: coordinate descent in the
//! condensed coordinates without forming the condensed matrix, O(N²·nv·ns) per pass. It
//! removes the slow null-space direction that the per-coordinate sweep cannot follow.
//!
//! **Performance, honestly** (BENCHMARKS.md, `mpc` section; AFTI-16 closed loops, ε = 1e-6):
//! the multiplier (outer) iteration is the bottleneck — with ρ = 1 and the inner problem solved
//! to 1e-10 a set-point step still takes ≈ 2 000 outer iterations, all in the dynamics residual
//! of the pitch and attack-angle rows. At the harness's weights (Wy = 100·I) the cost-weighted
//! E cuts the median sweeps per QP 1 838 → 395 and the p95 time 12×; at the §2.3 weights
//! (Wy = 10·I) it is neutral and the dynamics moves cut the sweeps 3 317 → 408 (median) at
//! T = 10, but they cost ≈ 1.3 sweeps per pass, lose at T = 20 on the harness problem
//! (median 4.2 vs 2.3 ms), fail to converge at T = 50 (impulse responses growing like
//! 1.31^m) and triple the time on the well-conditioned mass–spring chains, hence off by
//! default. Measured and not kept: a fixed ρ ∈ {0.1 … 100} (ρ = 1 best on AFTI-16; larger ρ
//! stalls the inner descent, with or without the moves; superseded by the automatic ρ), more inner sweeps or passes per multiplier step,
//! symmetric sweep order, exact stage-block updates (the within-stage coupling is not the
//! bottleneck), adaptive restart factors η ∈ {0, 1, 1.2, 2} (no better; never restarting
//! diverges), multiplier estimates from the adjoint recursion (diverges), starting the moves
//! only after 20 or 60 iterations (no better), β = 10 or 30 (β = 1 best over T = 10/20).
//! Optional, off by default: penalty adaptation by residual balancing (`rho_adapt_interval`;
//! with the moves it worsens the p95). Kept: the model-consistent warm-start tail and packed
//! column storage. Use the condensed active set where it applies; CDAL is the
//! construction-free path.
//!
//! **Anderson acceleration** (`anderson.rs`, opt-in: [`Settings::anderson`]): safeguarded
//! type-II Anderson extrapolation of the whole outer map x = (s̃, v, λ̃) ↦ T(x) (two sweeps and
//! one multiplier step) with memory 20, in place of the Nesterov step; the extrapolated z is
//! clipped into its boxes and the residuals recomputed. It attacks the slow multiplier mode
//! directly: sweeps per QP on the §2.3 AFTI-16 loop 3 446 → 234 (T = 10), 3 802 → 510
//! (T = 20), 6 136 → 294 at ε = 1e-8; on the harness sequences 2–3× fewer. The Anderson step
//! costs ≈ 1.8 sweeps at memory 20 on AFTI-16 T = 10 (2·m·n flops for the Gram column and
//! the extrapolation, an m×m Cholesky, the residuals afresh), so per outer iteration of two
//! sweeps the time is ≈ 1.9× and the time gain is smaller than the sweep gain
//! (BENCHMARKS.md, "CDAL with Anderson acceleration"). Measured and not kept: memory 3–10
//! (fewer gains), memory 40 (fewer sweeps, more time), ρ ≠ 1 with it (0.3 helps T = 10, hurts
//! the p95), the strict safeguard 1.0 (many rejections of useful non-monotone steps: 348 vs
//! 234 median at T = 10), Anderson on λ alone with z left to the sweeps (worse than none, QPs
//! unsolved). Not the
//! default because the accelerated iterate is much less smooth in the data (see
//! [`Settings::anderson`]). The generated C mirrors it (`codegen/csource.rs`, same
//! floating-point order, `mpc/tests/codegen.rs`).

#![allow(non_snake_case)]

mod anderson;
pub(crate) mod stage;
mod sweep;

use anderson::{Action, Anderson};

use crate::problem::soft::RELAXED_TOLERANCE;
use crate::{MpcProblem, MpcSolver, Solution, SolveStatus};
use stage::StageData;
pub use stage::StageProblem;

/// The stall guard's state within one solve (`Cdal::stall_guard`).
struct StallGuard {
    /// Symmetric sweeps from now on.
    symmetric: bool,
    /// The combined residual at the last halving, and its iteration.
    mark_c: f64,
    mark_at: usize,
}

/// How the iterations of one solve ended.
struct Outcome {
    status: SolveStatus,
    iterations: usize,
    sweeps: usize,
    pres: f64,
    dual: f64,
    use_best: bool,
}
use std::time::Instant;

/// CDAL settings, each with its default.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// Augmented-Lagrangian penalty ρ on the scaled dynamics residual when `auto_rho` is 0
    /// (default 1.0).
    pub rho: f64,
    /// Automatic penalty: ρ = `auto_rho` × the data's penalty scale
    /// (`StageData::penalty_scale`, recomputed at every solve from the scaled model and
    /// weights); 0 = the fixed `rho` (default AUTO_RHO).
    pub auto_rho: f64,
    /// Outer (multiplier) iteration budget (default 20 000).
    pub max_iter: usize,
    /// Coordinate sweeps per outer iteration before the multiplier step (default 1; 2 with
    /// Anderson acceleration, see [`Settings::anderson`]).
    pub inner_sweeps: usize,
    /// Adaptive CD–AL coupling: after `inner_sweeps`, keep sweeping (up to this many in all)
    /// while the largest coordinate change exceeds `max(eps_dual, coupling · pres)` (default 1 = off).
    pub max_inner_sweeps: usize,
    /// The κ of the adaptive coupling (default 0.1).
    pub coupling: f64,
    /// Dynamics-residual tolerance, unscaled ∞-norm (default 1e-6).
    pub eps_primal: f64,
    /// Iterate-change and KKT (projected gradient) tolerance, unscaled ∞-norm (default 1e-6).
    pub eps_dual: f64,
    /// Nesterov restart factor η (default 0.999; only with `anderson_memory = 0`).
    pub restart: f64,
    /// Outer iterations between failed KKT certificate attempts (default 10).
    pub kkt_interval: usize,
    /// Column-norm preconditioner E of §2.2 step 0 (default true).
    pub precondition: bool,
    /// β of the preconditioner E_j = √(‖Ā_{:,j}‖² + β·Q_jj): a larger dynamics penalty on
    /// the rows of cost-weighted coordinates (default 1; 0 = the plain column norm).
    pub cost_weight: f64,
    /// Warm start from the shifted previous solution (default true).
    pub warm_start: bool,
    /// Run the Farkas infeasibility test every 10 iterations (default true).
    pub detect_infeasibility: bool,
    /// Penalty adaptation: every this many outer iterations, double ρ when the dynamics
    /// residual exceeds 10× the KKT residual, halve it in the opposite case (ρ kept in
    /// [1e-3, 1e3], the Nesterov sequence restarted); 0 = fixed ρ (default 0). Measured on the
    /// AFTI-16 closed loop: 200 halves the sweeps at T = 10 but costs 24 % (median) and 2× (p95)
    /// at T = 20, hence off by default.
    pub rho_adapt_interval: usize,
    /// One pass of dynamics-consistent (condensed-coordinate) moves after the coordinate
    /// sweeps of every outer iteration (`sweep.rs`, `dynamics_sweep`; default false: see the
    /// module doc for where they pay).
    pub dynamics_moves: bool,
    /// Anderson acceleration of the outer map (`anderson.rs`): memory m (default 0 = off, the
    /// Nesterov multiplier step with adaptive restart; [`Settings::anderson`] gives the
    /// measured choice, memory 20 with 2 sweeps per outer iteration).
    pub anderson_memory: usize,
    /// Anderson safeguard: an extrapolated iterate is kept if its fixed-point residual is at
    /// most this factor times the residual it came from (default 1.5; 1 = strictly
    /// non-increasing).
    pub anderson_safeguard: f64,
    /// Stall guard: after this many outer iterations in which the combined residual
    /// `pres + dres` has not halved, every later sweep of the solve is symmetric (the reverse
    /// sweep followed by its mirror, `sweep::sweep_forward`; two sweeps per outer iteration);
    /// 0 = never (default STALL_WINDOW).
    pub stall_window: usize,
    /// Stall guard, second stage: at every further `stall_window` outer iterations without
    /// halving `pres + dres` once the sweeps are symmetric, ρ × this factor if the dynamics
    /// residual exceeds 10× the KKT residual (ρ at most 1e8; the multiplier step restarts);
    /// ≤ 1 = never (default STALL_PENALTY).
    pub stall_penalty: f64,
}

/// The default stall window (`Settings::stall_window`): long enough that the AFTI-16 T = 10/20
/// and mass–spring loops never reach it (their residual halves every ≈ 200 iterations). At
/// T = 50 it fires on slow solves: p95 sweeps 11 832 → 6 920, median 3 496 → 4 967 (2 000
/// would give 2 769 / 4 927, but then `tests/codegen_closed_loop.rs`'s CSTR linear-MPC loop,
/// where most CDAL solves end at the iteration limit, differs from the Rust loop by 9e-7).
pub const STALL_WINDOW: usize = 1000;

/// The default penalty factor of the stall guard's second stage (`Settings::stall_penalty`):
/// raises ρ only in solves that have already run 2 × `STALL_WINDOW` outer iterations without
/// converging, so the AFTI-16, mass–spring and §2.3 CSTR loops are unchanged to the sweep, and
/// cuts the QPs of `examples/cstr_mpc.gpm` at the iteration limit (BENCHMARKS.md, "CDAL on the
/// CSTR's linear MPC").
pub const STALL_PENALTY: f64 = 100.0;

/// The default multiple of the penalty scale (`Settings::auto_rho`).
pub const AUTO_RHO: f64 = 5.0;

impl Settings {
    /// The penalty ρ these settings give for data of penalty scale `scale`: `auto_rho` ×
    /// `scale` kept in [1e-8, 1e8] when `auto_rho` is finite and positive, else the fixed `rho`.
    pub fn penalty(&self, scale: f64) -> f64 {
        if self.auto_rho > 0.0 && self.auto_rho.is_finite() {
            (self.auto_rho * scale).clamp(1e-8, 1e8)
        } else {
            self.rho
        }
    }

    /// The defaults with Anderson acceleration (memory 20, safeguard 1.5, two sweeps per
    /// outer iteration): 3–15× fewer sweeps on AFTI-16 (BENCHMARKS.md, "CDAL with Anderson
    /// acceleration"), but not the default, because the returned iterate is far less smooth in
    /// the data: a 1e-15 relative change of x0 moves the AFTI-16 moves by up to 1.5e-4 (the
    /// Nesterov path: 2.5e-7), within the accuracy ε = 1e-6 gives (both ≈ 1e-4 from
    /// clarabel), but enough to break bit-level reproducibility between two paths that build
    /// the same QP with different round-off.
    pub fn anderson() -> Self {
        Self {
            anderson_memory: 20,
            anderson_safeguard: 1.5,
            inner_sweeps: 2,
            ..Self::default()
        }
    }
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            rho: 1.0,
            auto_rho: AUTO_RHO,
            max_iter: 20_000,
            inner_sweeps: 1,
            max_inner_sweeps: 1,
            coupling: 0.1,
            eps_primal: 1e-6,
            eps_dual: 1e-6,
            restart: 0.999,
            kkt_interval: 10,
            precondition: true,
            cost_weight: 1.0,
            warm_start: true,
            detect_infeasibility: true,
            rho_adapt_interval: 0,
            dynamics_moves: false,
            anderson_memory: 0,
            anderson_safeguard: 1.5,
            stall_window: STALL_WINDOW,
            stall_penalty: STALL_PENALTY,
        }
    }
}

/// The CDAL workspace (see the module doc).
pub struct Cdal {
    settings: Settings,
    data: StageData,
    /// s̃_0 … s̃_N (s̃_0 fixed), (N+1)·ns.
    s: Vec<f64>,
    /// v_0 … v_{N−1}, N·nv.
    v: Vec<f64>,
    /// Dynamics residuals r_0 … r_{N−1}, N·ns.
    r: Vec<f64>,
    lam: Vec<f64>,
    lam_hat: Vec<f64>,
    lam_prev: Vec<f64>,
    s_old: Vec<f64>,
    v_old: Vec<f64>,
    v_best: Vec<f64>,
    /// Unscaled warm-start copies of the last solution.
    warm_s: Vec<f64>,
    warm_v: Vec<f64>,
    warm_lam: Vec<f64>,
    has_warm: bool,
    /// Scratch for `Gᵀy` (N·ns + N·nv).
    scratch: Vec<f64>,
    /// Scratch for the objective of the returned moves.
    obj_work: Vec<f64>,
    /// Anderson acceleration: its workspace and the packed iterate x = (s̃_1…s̃_N, v, λ̃), its
    /// image T(x) and the next iterate.
    anderson: Anderson,
    aa_x: Vec<f64>,
    aa_f: Vec<f64>,
    aa_out: Vec<f64>,
    solution: Solution,
}

impl Cdal {
    /// A workspace for problems with `problem`'s dimensions and output structure.
    pub fn new(problem: &MpcProblem, settings: Settings) -> Self {
        Self::with_data(StageData::new(problem), settings)
    }

    /// A workspace for [`StageProblem`]s of `problem`'s dimensions (solve them with
    /// [`Cdal::solve_stage`]).
    pub fn new_stage(problem: &StageProblem, settings: Settings) -> Self {
        Self::with_data(StageData::new_stage(problem), settings)
    }

    fn with_data(data: StageData, settings: Settings) -> Self {
        let (ns, nv, n) = (data.ns, data.nv, data.horizon);
        Self {
            settings,
            s: vec![0.0; (n + 1) * ns],
            v: vec![0.0; n * nv],
            r: vec![0.0; n * ns],
            lam: vec![0.0; n * ns],
            lam_hat: vec![0.0; n * ns],
            lam_prev: vec![0.0; n * ns],
            s_old: vec![0.0; (n + 1) * ns],
            v_old: vec![0.0; n * nv],
            v_best: vec![0.0; n * nv],
            warm_s: vec![0.0; (n + 1) * ns],
            warm_v: vec![0.0; n * nv],
            warm_lam: vec![0.0; n * ns],
            has_warm: false,
            scratch: vec![0.0; n * (ns + nv)],
            // ≥ 2·nx + nu + ny (MPC objective; ny ≤ ns) and ≥ 2·ns (stage objective).
            obj_work: vec![0.0; 3 * ns + nv],
            anderson: Anderson::new(
                Self::packed_len(&data),
                settings.anderson_memory,
                settings.anderson_safeguard,
            ),
            aa_x: vec![0.0; Self::packed_len(&data)],
            aa_f: vec![0.0; Self::packed_len(&data)],
            aa_out: vec![0.0; Self::packed_len(&data)],
            solution: Solution::zeros(n, nv),
            data,
        }
    }

    /// The settings in use.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Changes the settings (keeps the warm start).
    pub fn set_settings(&mut self, settings: Settings) {
        self.settings = settings;
        self.anderson = Anderson::new(
            Self::packed_len(&self.data),
            settings.anderson_memory,
            settings.anderson_safeguard,
        );
    }

    /// Length of the packed outer iterate (s̃_1…s̃_N, v, λ̃).
    fn packed_len(d: &StageData) -> usize {
        d.horizon * (2 * d.ns + d.nv)
    }

    /// Packs (s̃_1…s̃_N, v, λ) into `out`.
    fn pack(d: &StageData, s: &[f64], v: &[f64], lam: &[f64], out: &mut [f64]) {
        let (a, rest) = out.split_at_mut(d.horizon * d.ns);
        let (b, c) = rest.split_at_mut(v.len());
        a.copy_from_slice(&s[d.ns..]);
        b.copy_from_slice(v);
        c.copy_from_slice(lam);
    }

    /// Unpacks `self.aa_out` into s̃, v (clipped into their boxes) and λ̂, and recomputes the
    /// residuals.
    fn unpack_anderson(&mut self) {
        let d = &self.data;
        let (ns, nv, n) = (d.ns, d.nv, d.horizon);
        let (a, rest) = self.aa_out.split_at(n * ns);
        let (b, c) = rest.split_at(n * nv);
        for (stage, src) in self.s[ns..].chunks_exact_mut(ns).zip(a.chunks_exact(ns)) {
            for (j, (t, &x)) in stage.iter_mut().zip(src).enumerate() {
                *t = d.admissible(j, x);
            }
        }
        for (k, (stage, src)) in self
            .v
            .chunks_exact_mut(nv)
            .zip(b.chunks_exact(nv))
            .enumerate()
        {
            for (j, (t, &x)) in stage.iter_mut().zip(src).enumerate() {
                let (lo, hi) = d.input_box(k, j);
                *t = x.clamp(lo, hi);
            }
        }
        self.lam_hat.copy_from_slice(c);
        sweep::residuals(d, &self.s, &self.v, &mut self.r);
    }

    /// The penalty ρ the last solve started from (the fixed `rho`, or the automatic one of the
    /// loaded data; penalty adaptation or the stall guard may have changed it during the solve).
    pub fn penalty(&self) -> f64 {
        self.settings.penalty(self.data.penalty_scale)
    }

    /// Anderson steps of the last solve: (extrapolated, rejected by the safeguard).
    pub fn anderson_counts(&self) -> (usize, usize) {
        (self.anderson.extrapolated, self.anderson.rejected)
    }

    /// The multipliers of the dynamics equalities of the last solve, unscaled, stage-major
    /// (`N·ns`, ns = nx + nu (+ ny when the outputs extend the state)).
    pub fn multipliers(&self) -> &[f64] {
        &self.warm_lam
    }

    /// Initialises z and λ (scaled) from the warm start or zero, clipped into the boxes.
    fn initialise(&mut self) {
        let (ns, nv, n) = (self.data.ns, self.data.nv, self.data.horizon);
        let d = &self.data;
        let warm = self.settings.warm_start && self.has_warm;
        for k in 1..=n {
            // Shift: stage k takes the previous stage k+1 (the last is repeated), moved by the
            // offset between the new s_0 and the previous prediction of it.
            let src = (k + 1).min(n);
            for j in 0..ns {
                let x = if warm {
                    let offset = d.s0[j] / d.scale[j] - self.warm_s[ns + j];
                    (self.warm_s[src * ns + j] + offset) * d.scale[j]
                } else {
                    0.0
                };
                self.s[k * ns + j] = d.admissible(j, x);
            }
        }
        self.s[..ns].copy_from_slice(&d.s0);
        for k in 0..n {
            let src = (k + 1).min(n - 1);
            for j in 0..nv {
                let x = if warm { self.warm_v[src * nv + j] } else { 0.0 };
                let (lo, hi) = d.input_box(k, j);
                self.v[k * nv + j] = x.clamp(lo, hi);
            }
            for i in 0..ns {
                // λ̃ = E⁻¹ λ keeps λᵀr invariant.
                let l = if warm {
                    self.warm_lam[src * ns + i] / d.scale[i]
                } else {
                    0.0
                };
                self.lam[k * ns + i] = l;
            }
        }
        if warm && n > 1 {
            // The appended stage holds the input (Δu = 0, clipped) and follows the model, so
            // the shifted iterate has no dynamics residual at the tail.
            for j in 0..nv {
                let (lo, hi) = d.input_box(n - 1, j);
                self.v[(n - 1) * nv + j] = 0.0f64.clamp(lo, hi);
            }
            let (head, tail) = self.s.split_at_mut(n * ns);
            let prev = &head[(n - 1) * ns..];
            for (i, t) in tail.iter_mut().enumerate() {
                *t = d.e[i];
            }
            for (j, &x) in prev.iter().enumerate() {
                for (i, a) in d.A.col(j) {
                    tail[i] += a * x;
                }
            }
            for j in 0..nv {
                let x = self.v[(n - 1) * nv + j];
                for (i, b) in d.B.col(j) {
                    tail[i] += b * x;
                }
            }
            for (i, t) in tail.iter_mut().enumerate() {
                *t = d.admissible(i, *t);
            }
        }
        self.lam_hat.copy_from_slice(&self.lam);
        self.lam_prev.copy_from_slice(&self.lam);
        sweep::residuals(d, &self.s, &self.v, &mut self.r);
    }

    /// The outer loop of §2.2 step 4 on the loaded, initialised workspace.
    fn iterate(&mut self) -> Outcome {
        let set = self.settings;
        let mut rho = set.penalty(self.data.penalty_scale);
        let (mut t, mut c_prev) = (1.0f64, f64::INFINITY);
        let (mut best_c, mut sweeps) = (f64::INFINITY, 0usize);
        let mut next_kkt = 0usize;
        let (mut pres, mut dres, mut kkt) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut status = SolveStatus::MaxIterations;
        let mut iterations = 0;
        let mut use_best = true;
        let accelerate = set.anderson_memory > 0;
        let mut guard = StallGuard {
            symmetric: false,
            mark_c: f64::INFINITY,
            mark_at: 0,
        };
        self.anderson.reset();
        for ell in 1..=set.max_iter {
            iterations = ell;
            self.s_old.copy_from_slice(&self.s);
            self.v_old.copy_from_slice(&self.v);
            if accelerate {
                // The Farkas test sees this iteration's multiplier step λ − λ̂ = ρ r.
                self.lam_prev.copy_from_slice(&self.lam_hat);
                Self::pack(&self.data, &self.s, &self.v, &self.lam_hat, &mut self.aa_x);
            }
            sweeps += self.inner_sweeps(rho, pres, guard.symmetric);
            if ell % 50 == 0 {
                // Limit the drift of the incremental residuals.
                sweep::residuals(&self.data, &self.s, &self.v, &mut self.r);
            }
            for ((l, lh), r) in self.lam.iter_mut().zip(&self.lam_hat).zip(&self.r) {
                *l = lh + rho * r;
            }
            pres = sweep::primal_residual(&self.data, &self.r);
            dres = sweep::change(&self.data, &self.s, &self.s_old, &self.v, &self.v_old);
            let c = pres + dres;
            if !c.is_finite() {
                status = SolveStatus::NumericalError;
                break;
            }
            if c < best_c {
                best_c = c;
                self.v_best.copy_from_slice(&self.v);
            }
            if self.stall_guard(&mut guard, ell, c, pres, &mut rho) {
                t = 1.0;
                c_prev = f64::INFINITY;
                self.anderson.reset();
            }
            if pres <= set.eps_primal && dres <= set.eps_dual && ell >= next_kkt {
                sweep::residuals(&self.data, &self.s, &self.v, &mut self.r);
                pres = sweep::primal_residual(&self.data, &self.r);
                kkt = sweep::kkt_residual(&self.data, &self.s, &self.v, &self.lam);
                if pres <= set.eps_primal && kkt <= set.eps_dual {
                    status = SolveStatus::Solved;
                    use_best = false;
                    break;
                }
                next_kkt = ell + set.kkt_interval;
            }
            if set.rho_adapt_interval > 0
                && ell % set.rho_adapt_interval == 0
                && self.adapt_penalty(pres, &mut rho)
            {
                t = 1.0;
                c_prev = f64::INFINITY;
            }
            if set.detect_infeasibility
                && ell % 10 == 0
                && pres > set.eps_primal
                && sweep::infeasible(
                    &self.data,
                    &self.s,
                    &self.lam,
                    &self.lam_prev,
                    &mut self.scratch,
                )
            {
                status = SolveStatus::Infeasible;
                break;
            }
            if accelerate {
                self.anderson_step();
            } else {
                self.nesterov(c, &mut t, &mut c_prev);
            }
        }
        if status == SolveStatus::NumericalError || status == SolveStatus::Infeasible {
            use_best = status == SolveStatus::NumericalError && best_c.is_finite();
        }
        Outcome {
            status,
            iterations,
            sweeps,
            pres,
            dual: if kkt.is_finite() { kkt } else { dres },
            use_best,
        }
    }

    /// The inner loop: `inner_sweeps` coordinate sweeps (more while the adaptive coupling asks
    /// for them), then the dynamics moves if on; returns the sweeps done.
    fn inner_sweeps(&mut self, rho: f64, pres: f64, symmetric: bool) -> usize {
        let set = &self.settings;
        let mut change = f64::INFINITY;
        let mut m = 0;
        while m < set.inner_sweeps
            || (m < set.max_inner_sweeps
                && change > set.eps_dual.max(set.coupling * pres.min(1e300)))
        {
            change = sweep::sweep(
                &self.data,
                rho,
                &mut self.s,
                &mut self.v,
                &mut self.r,
                &self.lam_hat,
            );
            m += 1;
            if symmetric {
                change = change.max(sweep::sweep_forward(
                    &self.data,
                    rho,
                    &mut self.s,
                    &mut self.v,
                    &mut self.r,
                    &self.lam_hat,
                ));
                m += 1;
            }
        }
        if set.dynamics_moves {
            sweep::dynamics_sweep(&self.data, &mut self.s, &mut self.v);
        }
        m
    }

    /// Residual balancing, the primal against the KKT (dual) residual: doubles or halves ρ
    /// (kept in [1e-3, 1e3]); true if ρ changed (the Anderson memory is then cleared).
    fn adapt_penalty(&mut self, pres: f64, rho: &mut f64) -> bool {
        let k = sweep::kkt_residual(&self.data, &self.s, &self.v, &self.lam);
        let factor = if pres > 10.0 * k && *rho < 1e3 {
            2.0
        } else if k > 10.0 * pres && *rho > 1e-3 {
            0.5
        } else {
            return false;
        };
        *rho *= factor;
        self.anderson.reset();
        true
    }

    /// The stall guard after outer iteration `ell` with combined residual `c`: the first
    /// window of `stall_window` iterations without halving `c` switches to symmetric sweeps,
    /// every later one may raise ρ; true if either happened (the multiplier step restarts).
    fn stall_guard(
        &mut self,
        g: &mut StallGuard,
        ell: usize,
        c: f64,
        pres: f64,
        rho: &mut f64,
    ) -> bool {
        let window = self.settings.stall_window;
        if c < 0.5 * g.mark_c {
            g.mark_c = c;
            g.mark_at = ell;
            return false;
        }
        if window == 0 || ell - g.mark_at <= window {
            return false;
        }
        g.mark_at = ell;
        if g.symmetric {
            self.settings.stall_penalty > 1.0 && self.raise_penalty(pres, rho)
        } else {
            // The cyclic sweep is not converging (it can cycle, as multi-block ADMM can):
            // switch to the symmetric sweep, whose multiplier iteration converges.
            g.symmetric = true;
            true
        }
    }

    /// The stall guard's penalty step: ρ × `stall_penalty` (at most 1e8) when the dynamics
    /// residual exceeds 10× the KKT residual; true if ρ changed.
    fn raise_penalty(&mut self, pres: f64, rho: &mut f64) -> bool {
        let kkt = sweep::kkt_residual(&self.data, &self.s, &self.v, &self.lam);
        let old = *rho;
        if pres > 10.0 * kkt {
            *rho = (*rho * self.settings.stall_penalty).min(1e8);
        }
        *rho != old
    }

    /// The Anderson step on the outer map: from x (packed before the sweeps) and T(x) = the
    /// current iterate to the next iterate.
    fn anderson_step(&mut self) {
        Self::pack(&self.data, &self.s, &self.v, &self.lam, &mut self.aa_f);
        match self.anderson.step(&self.aa_x, &self.aa_f, &mut self.aa_out) {
            Action::Plain => self.lam_hat.copy_from_slice(&self.lam),
            Action::Extrapolated | Action::Rejected => self.unpack_anderson(),
        }
    }

    /// Nesterov step on the multipliers with adaptive restart (§2.2 step 4.5–4.6), for the
    /// combined residual `c` of this iteration.
    fn nesterov(&mut self, c: f64, t: &mut f64, c_prev: &mut f64) {
        let eta = self.settings.restart;
        if c < eta * *c_prev {
            let t_next = 0.5 * (1.0 + (1.0 + 4.0 * *t * *t).sqrt());
            let beta = (*t - 1.0) / t_next;
            for ((lh, l), lp) in self.lam_hat.iter_mut().zip(&self.lam).zip(&self.lam_prev) {
                *lh = l + beta * (l - lp);
            }
            *t = t_next;
            *c_prev = c;
        } else {
            *t = 1.0;
            self.lam_hat.copy_from_slice(&self.lam);
            *c_prev /= eta;
        }
        self.lam_prev.copy_from_slice(&self.lam);
    }

    /// Stores the unscaled solution for the next warm start and fills `self.solution`.
    fn finish(&mut self, problem: &MpcProblem, status: SolveStatus, use_best: bool) {
        self.store_warm(status);
        let (nv, n, free) = (self.data.nv, self.data.horizon, self.data.free_stages);
        let v = if use_best { &self.v_best } else { &self.v };
        // Moves made exactly feasible for the Δu and u bounds.
        let du = &mut self.solution.du;
        for j in 0..nv {
            let mut u = problem.u_prev[j];
            for k in 0..n {
                let lo = problem.du_min[j].max(problem.u_min[j] - u);
                let hi = problem.du_max[j].min(problem.u_max[j] - u);
                let x = v[k * nv + j];
                let m = if lo <= hi {
                    x.clamp(lo, hi)
                } else {
                    x.clamp(problem.du_min[j], problem.du_max[j])
                };
                du[k * nv + j] = if status == SolveStatus::Infeasible || k >= free {
                    0.0
                } else {
                    m
                };
                u += du[k * nv + j];
            }
        }
        self.solution.status = status;
        self.solution.objective = problem.objective_in(&self.solution.du, &mut self.obj_work);
    }

    /// Keeps the unscaled iterate and multipliers for the next warm start.
    fn store_warm(&mut self, status: SolveStatus) {
        let (ns, n) = (self.data.ns, self.data.horizon);
        let d = &self.data;
        for k in 0..=n {
            for j in 0..ns {
                self.warm_s[k * ns + j] = self.s[k * ns + j] / d.scale[j];
            }
        }
        for k in 0..n {
            for i in 0..ns {
                self.warm_lam[k * ns + i] = self.lam[k * ns + i] * d.scale[i];
            }
        }
        self.warm_v.copy_from_slice(&self.v);
        self.has_warm = status != SolveStatus::Infeasible && status != SolveStatus::NumericalError;
    }

    /// Solves a [`StageProblem`] (workspace from [`Cdal::new_stage`]); the solution's `du`
    /// holds the inputs v_0 … v_{N−1} (clipped into their boxes by construction) and
    /// `objective` the stage cost of [`StageProblem::objective`].
    pub fn solve_stage(&mut self, problem: &StageProblem) -> &Solution {
        let start = Instant::now();
        if !self.data.fits_stage(problem) {
            self.solution.du.iter_mut().for_each(|v| *v = 0.0);
            self.solution.status = SolveStatus::NumericalError;
            self.solution.info = Default::default();
            return &self.solution;
        }
        self.data.load_stage(
            problem,
            self.settings.precondition,
            self.settings.cost_weight,
        );
        self.initialise();
        let out = self.iterate();
        self.store_warm(out.status);
        let v = if out.use_best { &self.v_best } else { &self.v };
        self.solution.du.copy_from_slice(v);
        if out.status == SolveStatus::Infeasible {
            self.solution.du.iter_mut().for_each(|v| *v = 0.0);
        }
        self.solution.status = out.status;
        self.solution.objective = problem.objective_in(&self.solution.du, &mut self.obj_work);
        self.record(&out, start);
        &self.solution
    }

    fn record(&mut self, out: &Outcome, start: Instant) {
        let info = &mut self.solution.info;
        info.iterations = out.iterations;
        info.inner_iterations = out.sweeps;
        info.primal_residual = out.pres;
        info.dual_residual = out.dual;
        info.solve_time_s = start.elapsed().as_secs_f64();
    }
}

impl MpcSolver for Cdal {
    fn solve(&mut self, problem: &MpcProblem) -> &Solution {
        let start = Instant::now();
        let set = self.settings;
        if problem.horizon != self.data.horizon
            || problem.nu() != self.data.nv
            || !self.data.map.fits(problem)
        {
            // A workspace is built for one structure; say so rather than index out of bounds.
            self.solution.du.iter_mut().for_each(|v| *v = 0.0);
            self.solution.status = SolveStatus::NumericalError;
            self.solution.info = Default::default();
            return &self.solution;
        }
        self.data.load(problem, set.precondition, set.cost_weight);
        self.initialise();
        let out = self.iterate();
        self.finish(problem, out.status, out.use_best);
        self.record(&out, start);
        let violation = self.data.soft_violation(&self.s);
        self.solution.info.output_violation = violation;
        if out.status == SolveStatus::Solved && violation > RELAXED_TOLERANCE {
            self.solution.status = SolveStatus::Relaxed;
        }
        &self.solution
    }

    fn reset_warm_start(&mut self) {
        self.has_warm = false;
    }
}
