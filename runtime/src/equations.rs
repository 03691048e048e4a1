//! The adapter from [`SemiExplicitDae`] to diffsol's `OdeEquations` (the custom-equations path
//! of dependencies.md §3.6): the compiler's sparsity pattern is handed over as is, no NaN
//! probing, no colouring; the Jacobian values are copied into diffsol's matrix in place.
//! Everything diffsol-generic in the crate lives here and in [`crate::simulate`].

use std::cell::{Cell, RefCell};

use diffsol::matrix::sparsity::MatrixSparsity;
use diffsol::{
    ConstantOp, FaerSparseMat, LinearOp, Matrix, MatrixCommon, NalgebraMat, NonLinearOp,
    NonLinearOpJacobian, OdeEquations, OdeEquationsRef, Op, UnitCallable, Vector, VectorCommon,
};

use crate::dae::{SemiExplicitDae, Structure};

type V<M> = <M as MatrixCommon>::V;
type C<M> = <M as MatrixCommon>::C;

/// What the adapter needs from a diffsol matrix type beyond `Matrix`: how to build its
/// sparsity from our pattern and how to write values into it.
pub(crate) trait Storage: Matrix<T = f64> {
    fn jacobian_sparsity(n: usize, pattern: &[(usize, usize)]) -> Option<Self::Sparsity>;
    fn mass_sparsity(n: usize, nx: usize) -> Option<Self::Sparsity>;
    /// Write `values` (in pattern order) into `m`. `slots` caches the positions.
    fn fill_jacobian(
        m: &mut Self,
        pattern: &[(usize, usize)],
        values: &[f64],
        slots: &mut Vec<usize>,
    );
    fn fill_mass(m: &mut Self, nx: usize);
    /// Copy a host vector out.
    fn read(v: &V<Self>, out: &mut [f64]);
}

impl Storage for NalgebraMat<f64> {
    fn jacobian_sparsity(_n: usize, _pattern: &[(usize, usize)]) -> Option<Self::Sparsity> {
        None
    }
    fn mass_sparsity(_n: usize, _nx: usize) -> Option<Self::Sparsity> {
        None
    }
    fn fill_jacobian(
        m: &mut Self,
        pattern: &[(usize, usize)],
        values: &[f64],
        _slots: &mut Vec<usize>,
    ) {
        let a = m.inner_mut();
        a.fill(0.0);
        for (&(i, j), &v) in pattern.iter().zip(values) {
            a[(i, j)] = v;
        }
    }
    fn fill_mass(m: &mut Self, nx: usize) {
        let a = m.inner_mut();
        a.fill(0.0);
        for i in 0..nx {
            a[(i, i)] = 1.0;
        }
    }
    fn read(v: &V<Self>, out: &mut [f64]) {
        out.copy_from_slice(&v.inner().as_slice()[..out.len()]);
    }
}

impl Storage for FaerSparseMat<f64> {
    fn jacobian_sparsity(n: usize, pattern: &[(usize, usize)]) -> Option<Self::Sparsity> {
        Some(
            <Self::Sparsity as MatrixSparsity<Self>>::try_from_indices(n, n, pattern.to_vec())
                .expect("pattern validated by Structure::of"),
        )
    }
    fn mass_sparsity(n: usize, nx: usize) -> Option<Self::Sparsity> {
        Some(
            <Self::Sparsity as MatrixSparsity<Self>>::try_from_indices(
                n,
                n,
                (0..nx).map(|i| (i, i)).collect(),
            )
            .expect("diagonal pattern"),
        )
    }
    fn fill_jacobian(
        m: &mut Self,
        pattern: &[(usize, usize)],
        values: &[f64],
        slots: &mut Vec<usize>,
    ) {
        let a = &mut m.inner_mut()[0];
        if slots.len() != pattern.len() || a.val().len() != pattern.len() {
            let col_ptr = a.symbolic().col_ptr();
            let row_idx = a.symbolic().row_idx();
            slots.clear();
            for &(i, j) in pattern {
                let range = col_ptr[j]..col_ptr[j + 1];
                let pos = row_idx[range.clone()]
                    .iter()
                    .position(|&r| r == i)
                    .expect("Jacobian matrix has the pattern's structure");
                slots.push(range.start + pos);
            }
        }
        let val = a.val_mut();
        for (&s, &v) in slots.iter().zip(values) {
            val[s] = v;
        }
    }
    fn fill_mass(m: &mut Self, _nx: usize) {
        m.inner_mut()[0].val_mut().iter_mut().for_each(|v| *v = 1.0);
    }
    fn read(v: &V<Self>, out: &mut [f64]) {
        let col = v.inner().col(0);
        for (o, x) in out.iter_mut().zip(col.iter()) {
            *o = *x;
        }
    }
}

/// Counters kept by the adapter (diffsol's own count the solver's side).
#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub residuals: Cell<usize>,
    pub jacobians: Cell<usize>,
    /// The first non-finite residual row seen since the last reset: (t, row).
    pub non_finite: Cell<Option<(f64, usize)>>,
}

pub(crate) struct DaeEquations<'d, M: Storage> {
    pub dae: &'d dyn SemiExplicitDae,
    ctx: C<M>,
    nx: usize,
    n: usize,
    /// The inputs the equations are evaluated at, behind a `RefCell`: the solver kept alive
    /// across input changes borrows the problem for the whole run, so a change is written
    /// through a shared reference ([`crate::simulate`]).
    pub inputs: RefCell<Vec<f64>>,
    pub y0: Vec<f64>,
    pattern: Vec<(usize, usize)>,
    jac_sparsity: Option<M::Sparsity>,
    mass_sparsity: Option<M::Sparsity>,
    jac_values: RefCell<Vec<f64>>,
    slots: RefCell<Vec<usize>>,
    /// Host copy of the state for Jacobian evaluations.
    host: RefCell<Vec<f64>>,
    /// Hand the last evaluated Jacobian to the next Newton-matrix setup instead of evaluating
    /// a new one (set when BDF restarts after an input change: its Newton matrix starts from
    /// the Jacobian it was using). Cleared by that setup, so a Newton failure afterwards
    /// evaluates a fresh Jacobian.
    pub carry_jacobian: Cell<bool>,
    pub counters: Counters,
}

impl<'d, M: Storage> DaeEquations<'d, M> {
    pub fn new(
        dae: &'d dyn SemiExplicitDae,
        structure: &Structure,
        y0: Vec<f64>,
        inputs: Vec<f64>,
        ctx: C<M>,
    ) -> Self {
        let n = structure.n;
        Self {
            dae,
            ctx,
            nx: structure.nx,
            n,
            inputs: RefCell::new(inputs),
            y0,
            jac_sparsity: M::jacobian_sparsity(n, &structure.pattern),
            mass_sparsity: M::mass_sparsity(n, structure.nx),
            jac_values: RefCell::new(vec![0.0; structure.pattern.len()]),
            slots: RefCell::new(Vec::new()),
            host: RefCell::new(vec![0.0; n]),
            carry_jacobian: Cell::new(false),
            pattern: structure.pattern.clone(),
            counters: Counters::default(),
        }
    }

    /// Copy the last evaluated Jacobian values (pattern order) into `out`; their evaluation
    /// count, or `None` before the first evaluation.
    pub fn last_jacobian(&self, out: &mut [f64]) -> Option<usize> {
        let count = self.counters.jacobians.get();
        (count > 0).then(|| {
            out.copy_from_slice(&self.jac_values.borrow());
            count
        })
    }

    fn eval_jacobian(&self, x: &V<M>, t: f64) {
        let mut vals = self.jac_values.borrow_mut();
        let mut host = self.host.borrow_mut();
        M::read(x, &mut host);
        self.dae
            .jacobian_values(t, &host, &self.inputs.borrow(), &mut vals);
        self.counters
            .jacobians
            .set(self.counters.jacobians.get() + 1);
    }
}

pub(crate) struct RhsOp<'a, 'd, M: Storage>(&'a DaeEquations<'d, M>);
pub(crate) struct MassOp<'a, 'd, M: Storage>(&'a DaeEquations<'d, M>);
pub(crate) struct InitOp<'a, 'd, M: Storage>(&'a DaeEquations<'d, M>);

macro_rules! impl_op {
    ($ty:ty, $s:ident => $eq:expr) => {
        impl<M: Storage> Op for $ty {
            type T = f64;
            type V = V<M>;
            type M = M;
            type C = C<M>;
            fn context(&self) -> &Self::C {
                let $s = self;
                &$eq.ctx
            }
            fn nstates(&self) -> usize {
                let $s = self;
                $eq.n
            }
            fn nout(&self) -> usize {
                let $s = self;
                $eq.n
            }
            fn nparams(&self) -> usize {
                let $s = self;
                $eq.inputs.borrow().len()
            }
        }
    };
}

impl_op!(DaeEquations<'_, M>, s => s);
impl_op!(RhsOp<'_, '_, M>, s => s.0);
impl_op!(MassOp<'_, '_, M>, s => s.0);
impl_op!(InitOp<'_, '_, M>, s => s.0);

impl<M: Storage> NonLinearOp for RhsOp<'_, '_, M> {
    fn call_inplace(&self, x: &Self::V, t: f64, y: &mut Self::V) {
        let eq = self.0;
        y.for_each_batch_host([x], |y, [x], _| {
            eq.dae.residual(t, x, &eq.inputs.borrow(), y);
            if eq.counters.non_finite.get().is_none()
                && let Some(row) = y.iter().position(|v| !v.is_finite())
            {
                eq.counters.non_finite.set(Some((t, row)));
            }
        });
        eq.counters.residuals.set(eq.counters.residuals.get() + 1);
    }
}

impl<M: Storage> NonLinearOpJacobian for RhsOp<'_, '_, M> {
    fn jac_mul_inplace(&self, x: &Self::V, t: f64, v: &Self::V, y: &mut Self::V) {
        let eq = self.0;
        eq.eval_jacobian(x, t);
        let vals = eq.jac_values.borrow();
        y.for_each_batch_host([v], |y, [v], _| {
            y.iter_mut().for_each(|e| *e = 0.0);
            for (&(i, j), &a) in eq.pattern.iter().zip(vals.iter()) {
                y[i] += a * v[j];
            }
        });
    }
    fn jacobian_inplace(&self, x: &Self::V, t: f64, y: &mut Self::M) {
        let eq = self.0;
        if !(eq.carry_jacobian.replace(false) && eq.counters.jacobians.get() > 0) {
            eq.eval_jacobian(x, t);
        }
        M::fill_jacobian(
            y,
            &eq.pattern,
            &eq.jac_values.borrow(),
            &mut eq.slots.borrow_mut(),
        );
    }
    fn jacobian_sparsity(&self) -> Option<<Self::M as Matrix>::Sparsity> {
        self.0.jac_sparsity.clone()
    }
}

impl<M: Storage> LinearOp for MassOp<'_, '_, M> {
    fn gemv_inplace(&self, x: &Self::V, _t: f64, beta: f64, y: &mut Self::V) {
        let nx = self.0.nx;
        y.for_each_batch_host([x], |y, [x], _| {
            for i in 0..y.len() {
                let mx = if i < nx { x[i] } else { 0.0 };
                y[i] = mx + beta * y[i];
            }
        });
    }
    fn matrix_inplace(&self, _t: f64, y: &mut Self::M) {
        M::fill_mass(y, self.0.nx);
    }
    fn sparsity(&self) -> Option<<Self::M as Matrix>::Sparsity> {
        self.0.mass_sparsity.clone()
    }
}

impl<M: Storage> ConstantOp for InitOp<'_, '_, M> {
    fn call_inplace(&self, _t: f64, y: &mut Self::V) {
        let y0 = &self.0.y0;
        y.for_each_batch_host([], |y, [], _| y.copy_from_slice(y0));
    }
}

impl<'a, 'd, M: Storage> OdeEquationsRef<'a> for DaeEquations<'d, M> {
    type Mass = MassOp<'a, 'd, M>;
    type Rhs = RhsOp<'a, 'd, M>;
    type Root = UnitCallable<M>;
    type Init = InitOp<'a, 'd, M>;
    type Out = UnitCallable<M>;
    type Reset = UnitCallable<M>;
}

impl<'d, M: Storage> OdeEquations for DaeEquations<'d, M> {
    fn rhs(&self) -> RhsOp<'_, 'd, M> {
        RhsOp(self)
    }
    fn mass(&self) -> Option<MassOp<'_, 'd, M>> {
        Some(MassOp(self))
    }
    fn init(&self) -> InitOp<'_, 'd, M> {
        InitOp(self)
    }
    fn set_params(&mut self, p: &Self::V) {
        M::read(p, self.inputs.get_mut());
    }
    fn get_params(&self, p: &mut Self::V) {
        let u = &*self.inputs.borrow();
        p.for_each_batch_host([], |p, [], _| p.copy_from_slice(u));
    }
}
