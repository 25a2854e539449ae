//! Yoshikawa's manipulability measure w(q) = sqrt(det(J Jᵀ)) (Yoshikawa 1985; the paper §III)
//! and its gradient ∂w/∂q, two ways:
//!
//! - **Analytic** (as pink's `ManipulabilityTask`, after Haviland & Corke 2021): with A = J Jᵀ,
//!   d det A = det A · tr(A⁻¹ dA) and dA = H_i Jᵀ + J H_iᵀ, so
//!   ∂w/∂q_i = w · tr(A⁻¹ H_i Jᵀ) = w · Σ_j (A⁻¹ J)_{:,j} · (H_i)_{:,j},
//!   where H_i = ∂J/∂q_i is the kinematic Hessian ([`crate::model::jacobian_derivative_column`]).
//! - **Finite differences**, the paper's Algorithm 1: J(1,i) = (w(q + Δq e_i) − w(q)) / Δq.
//!
//! `tests/jacobians.rs` shows the two agree. At an exact singularity (A not positive definite)
//! the analytic form divides by zero, so the finite-difference form is used there: the output is
//! always finite.
//!
//! The gradient is the most expensive evaluation of a step (n Hessian columns, or n forward
//! kinematics), and a set-based manipulability task and its twin need the same one: the
//! [`Manipulability`] task computes it once per step per distinct (rows, gradient) in the
//! [`Cache`] of [`super::Shared`], and the other tasks copy it.

use nalgebra::{Const, DVector, Dim, SMatrix, SVector};

use super::{scalar_target_methods, Context, Kind, Rows, ScalarTarget, Shared, Target, TaskError};
use crate::model::{forward_kinematics, jacobian_derivative_column, Data, Model};
use crate::numeric::dls::SmallSymmetric;

/// The manipulability task: σ = w(q), J = ∂w/∂q (1 row). Its target w_d is for the optimization
/// role (a twin's "beyond the maximum", §III); set-based, the solver drives it to its safety
/// threshold instead (eq. 10).
#[derive(Debug, Clone, PartialEq)]
pub struct Manipulability {
    rows: ManipulabilityRows,
    gradient: Gradient,
    target: ScalarTarget,
}

impl Manipulability {
    /// Manipulability of `rows`, its gradient by `gradient`, holding its current value.
    pub fn new(rows: ManipulabilityRows, gradient: Gradient) -> Self {
        Self {
            rows,
            gradient,
            target: ScalarTarget::default(),
        }
    }

    /// Which Jacobian the measure is of.
    pub fn rows(&self) -> ManipulabilityRows {
        self.rows
    }

    /// How ∂w/∂q is computed.
    pub fn gradient(&self) -> Gradient {
        self.gradient
    }
}

impl Kind for Manipulability {
    fn type_name(&self) -> &'static str {
        "manipulability"
    }

    fn dim(&self) -> usize {
        1
    }

    fn describe(&self, _model: &Model) -> String {
        format!(
            "manipulability({}, gradient {})",
            self.rows.name(),
            self.gradient.name()
        )
    }

    fn reserve(&self, model: &Model, shared: &mut Shared) {
        shared
            .manipulability
            .reserve(self.rows, self.gradient, model.dof());
    }

    scalar_target_methods!();

    #[inline]
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        let w = ctx.shared.manipulability.evaluate(
            ctx.model,
            ctx.data,
            ctx.q,
            self.rows,
            self.gradient,
            out.jacobian.as_mut_slice(),
        );
        self.target.write(w, out);
    }
}

/// w and ∂w/∂q of one (rows, gradient) this step.
#[derive(Debug, Clone)]
struct Slot {
    rows: ManipulabilityRows,
    gradient: Gradient,
    /// Computed for this step's q.
    fresh: bool,
    value: f64,
    grad: Vec<f64>,
}

/// The per-step cache of manipulability values and gradients, one slot per distinct
/// (rows, gradient) of the hierarchy, reserved at setup.
#[derive(Debug, Clone)]
pub struct Cache {
    scratch: Scratch,
    slots: Vec<Slot>,
}

impl Cache {
    /// An empty cache for `model`.
    pub fn new(model: &Model) -> Self {
        Self {
            scratch: Scratch::new(model),
            slots: Vec::new(),
        }
    }

    /// A slot for (rows, gradient), unless there is one (setup time).
    pub fn reserve(&mut self, rows: ManipulabilityRows, gradient: Gradient, dof: usize) {
        if !self
            .slots
            .iter()
            .any(|s| s.rows == rows && s.gradient == gradient)
        {
            self.slots.push(Slot {
                rows,
                gradient,
                fresh: false,
                value: f64::NAN,
                grad: vec![0.0; dof],
            });
        }
    }

    /// A new step: every slot is stale.
    pub fn begin_step(&mut self) {
        for s in &mut self.slots {
            s.fresh = false;
        }
    }

    /// w(q), with ∂w/∂q written into `grad`: from the slot if it was computed this step, else
    /// computed (and kept in the slot when one was reserved). Allocation-free.
    #[inline]
    pub fn evaluate(
        &mut self,
        model: &Model,
        data: &Data,
        q: &[f64],
        rows: ManipulabilityRows,
        gradient: Gradient,
        grad: &mut [f64],
    ) -> f64 {
        let Self { scratch, slots } = self;
        let Some(slot) = slots
            .iter_mut()
            .find(|s| s.rows == rows && s.gradient == gradient && s.grad.len() == grad.len())
        else {
            // Not reserved: computed alone, still correct.
            return value_and_gradient(model, data, q, rows, gradient, scratch, grad);
        };
        if slot.fresh {
            grad.copy_from_slice(&slot.grad);
        } else {
            // The first task this step computes straight into its own rows, then keeps a copy.
            slot.value = value_and_gradient(model, data, q, rows, gradient, scratch, grad);
            slot.grad.copy_from_slice(grad);
            slot.fresh = true;
        }
        slot.value
    }
}

/// Which Jacobian the measure is of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ManipulabilityRows {
    /// The 6×n geometric Jacobian.
    Pose,
    /// Its 3×n linear (position) rows.
    Position,
}

impl ManipulabilityRows {
    /// YAML name.
    pub fn name(self) -> &'static str {
        match self {
            ManipulabilityRows::Pose => "pose",
            ManipulabilityRows::Position => "position",
        }
    }
}

/// How ∂w/∂q is computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gradient {
    /// Closed form through the kinematic Hessian (default: exact and cheaper).
    Analytic,
    /// The paper's Algorithm 1: forward differences with step `step` [rad].
    FiniteDifference {
        /// Δq.
        step: f64,
    },
}

impl Gradient {
    /// YAML name.
    pub fn name(self) -> String {
        match self {
            Gradient::Analytic => "analytic".into(),
            Gradient::FiniteDifference { step } => format!("finite_difference(Δq = {step})"),
        }
    }
}

/// Scratch for evaluating manipulability without allocating: a second [`Data`] and q buffer for
/// the finite-difference form.
#[derive(Debug, Clone)]
pub struct Scratch {
    data: Data,
    q: DVector<f64>,
}

impl Scratch {
    /// Allocate for `model`.
    pub fn new(model: &Model) -> Self {
        Self {
            data: model.data(),
            q: DVector::zeros(model.dof()),
        }
    }
}

/// w(q) from a filled [`Data`].
pub fn value(data: &Data, rows: ManipulabilityRows) -> f64 {
    fn w<const M: usize>(a: SMatrix<f64, M, M>) -> f64
    where
        SMatrix<f64, M, M>: SmallSymmetric,
    {
        // det(J Jᵀ) ≥ 0 in exact arithmetic; clamp the rounding.
        a.det().max(0.0).sqrt()
    }
    match rows {
        ManipulabilityRows::Pose => w::<6>(gram::<6>(data)),
        ManipulabilityRows::Position => w::<3>(gram::<3>(data)),
    }
}

/// Which side of the singularity w = 0 a square Jacobian is on: the sign of det J, for the
/// top M rows of the geometric Jacobian of an arm with exactly M joints (a 6-joint arm's pose
/// rows, a 3-joint arm's position rows); `None` for a redundant arm. For a square J,
/// w = |det J|: w has a kink at the singularity, where det J changes sign, so a path whose end
/// is on the other side passed w = 0 on the way although w at both ends is positive
/// (`solver/probe.rs`). A redundant arm's w = √det(J Jᵀ) meets 0 only on a set a straight path
/// misses, so its w along the path is smooth. Allocation-free.
pub fn singularity_side(data: &Data, rows: ManipulabilityRows) -> Option<bool> {
    let j = &data.jacobian;
    match rows {
        ManipulabilityRows::Pose if j.ncols() == 6 => {
            Some(j.fixed_view::<6, 6>(0, 0).into_owned().determinant() >= 0.0)
        }
        ManipulabilityRows::Position if j.ncols() == 3 => {
            Some(j.fixed_view::<3, 3>(0, 0).into_owned().determinant() >= 0.0)
        }
        _ => None,
    }
}

/// A = J Jᵀ for the top M rows of the geometric Jacobian (written out: a transposed dynamic view
/// would allocate).
fn gram<const M: usize>(data: &Data) -> SMatrix<f64, M, M> {
    let j = &data.jacobian;
    let mut a = SMatrix::<f64, M, M>::zeros();
    for r in 0..M {
        for c in r..M {
            let s = j.row(r).dot(&j.row(c));
            a[(r, c)] = s;
            a[(c, r)] = s;
        }
    }
    a
}

/// Evaluate w(q) and write ∂w/∂q into `grad` (length n). Requires [`forward_kinematics`] for `q`
/// in `data`. Allocation-free.
pub fn value_and_gradient(
    model: &Model,
    data: &Data,
    q: &[f64],
    rows: ManipulabilityRows,
    gradient: Gradient,
    scratch: &mut Scratch,
    grad: &mut [f64],
) -> f64 {
    if let Gradient::Analytic = gradient {
        let analytic = match rows {
            ManipulabilityRows::Pose => analytic::<6>(model, data, gram::<6>(data), grad),
            ManipulabilityRows::Position => analytic::<3>(model, data, gram::<3>(data), grad),
        };
        if let Some(w) = analytic {
            return w;
        }
    }
    let step = match gradient {
        Gradient::FiniteDifference { step } => step,
        // Analytic failed (A singular): Algorithm 1 with a small step keeps the output finite.
        Gradient::Analytic => 1e-6,
    };
    finite_difference(model, data, q, rows, step, scratch, grad)
}

/// The analytic gradient, or `None` if A = J Jᵀ is not positive definite.
fn analytic<const M: usize>(
    model: &Model,
    data: &Data,
    a: SMatrix<f64, M, M>,
    grad: &mut [f64],
) -> Option<f64>
where
    Const<M>: Dim,
{
    let chol = crate::numeric::chol::Cholesky::new(&a)?;
    // w = sqrt(det A) = Π L_ii.
    let w: f64 = chol.diagonal_product();
    if !(w > 0.0 && w.is_finite()) {
        return None;
    }
    let n = model.dof();
    for g in grad.iter_mut() {
        *g = 0.0;
    }
    for j in 0..n {
        // b_j = A⁻¹ J_j (column j of A⁻¹ J).
        let mut b: SVector<f64, M> = data.jacobian.fixed_view::<M, 1>(0, j).into_owned();
        chol.solve_mut(&mut b);
        for (i, g) in grad.iter_mut().enumerate().take(n) {
            let h = jacobian_derivative_column(model, data, i, j);
            *g += b.dot(&h.fixed_rows::<M>(0));
        }
    }
    for g in grad.iter_mut() {
        *g *= w;
    }
    Some(w)
}

/// The paper's Algorithm 1 (forward differences).
fn finite_difference(
    model: &Model,
    data: &Data,
    q: &[f64],
    rows: ManipulabilityRows,
    step: f64,
    scratch: &mut Scratch,
    grad: &mut [f64],
) -> f64 {
    let w = value(data, rows);
    let n = model.dof();
    scratch.q.as_mut_slice().copy_from_slice(&q[..n]);
    for (i, g) in grad.iter_mut().enumerate().take(n) {
        scratch.q[i] = q[i] + step;
        forward_kinematics(model, &mut scratch.data, scratch.q.as_slice());
        let w_inc = value(&scratch.data, rows);
        *g = (w_inc - w) / step;
        scratch.q[i] = q[i];
    }
    w
}
