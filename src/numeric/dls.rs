//! The singularity-robust (damped) inverse of one level, on the stack.
//!
//! For an m×n block J̃ (m ∈ {1, 3, 6}) the damped least-squares inverse is
//! J̃# = J̃ᵀ (J̃ J̃ᵀ + λ² I)⁻¹ (Nakamura & Hanafusa 1986; Wampler 1986). The damping follows the
//! smallest singular value σ_min of J̃ (Chiaverini 1997, "Singularity-robust task-priority
//! redundancy resolution", and Maciejewski & Klein 1988):
//!
//! ```text
//!   λ² = 0                              if σ_min ≥ ε
//!   λ² = (1 − (σ_min / ε)²) · λ_max²    otherwise
//! ```
//!
//! so away from singularities the inverse is the exact Moore–Penrose one (paper eq. 5) and near
//! them λ rises smoothly to λ_max as σ_min falls to 0. σ_min² is the smallest eigenvalue of the
//! m×m matrix J̃J̃ᵀ, computed on the stack. A floor of [`LAMBDA2_FLOOR`] keeps the Cholesky
//! factorisation defined when λ_max = 0 and J̃ loses rank.

use nalgebra::{Const, Dim, Matrix1, SMatrix};

/// The small symmetric matrices the solver meets (m ≤ 8): concrete impls, because
/// nalgebra's eigen-decomposition and determinant need dimension bounds a bare const generic
/// cannot name.
pub trait SmallSymmetric: Sized {
    /// Smallest eigenvalue.
    fn min_eigenvalue(&self) -> f64;
    /// Determinant.
    fn det(&self) -> f64;
    /// Pseudo-inverse with every eigenvalue ≤ `tol` treated as zero.
    fn truncated_inverse(&self, tol: f64) -> Self;
}

impl SmallSymmetric for Matrix1<f64> {
    fn min_eigenvalue(&self) -> f64 {
        self[(0, 0)]
    }
    fn det(&self) -> f64 {
        self[(0, 0)]
    }
    fn truncated_inverse(&self, tol: f64) -> Self {
        let a = self[(0, 0)];
        Matrix1::new(if a > tol { 1.0 / a } else { 0.0 })
    }
}

macro_rules! small_symmetric {
    ($($m:literal),*) => {$(
        impl SmallSymmetric for SMatrix<f64, $m, $m> {
            fn min_eigenvalue(&self) -> f64 {
                self.symmetric_eigenvalues().min()
            }
            fn det(&self) -> f64 {
                self.determinant()
            }
            fn truncated_inverse(&self, tol: f64) -> Self {
                let e = self.symmetric_eigen();
                let mut out = Self::zeros();
                for (k, &l) in e.eigenvalues.iter().enumerate() {
                    if l > tol {
                        let v = e.eigenvectors.column(k);
                        out += v * v.transpose() / l;
                    }
                }
                out
            }
        }
    )*};
}
small_symmetric!(2, 3, 4, 5, 6, 7, 8);

/// Smallest λ² ever used, so that J̃J̃ᵀ + λ²I stays positive definite even with λ_max = 0.
pub const LAMBDA2_FLOOR: f64 = 1e-12;

/// Damping parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    /// λ_max, the damping reached at an exact singularity.
    pub max: f64,
    /// ε, the singular value below which damping starts.
    pub threshold: f64,
}

/// λ² for a Gram matrix A = J̃J̃ᵀ, and σ_min of J̃ — exact when it is below ε; reported as ε when
/// it is at or above ε (the value then does not matter and its eigen-decomposition is skipped).
#[inline]
pub fn damping_for<const M: usize>(a: &SMatrix<f64, M, M>, d: Damping) -> (f64, f64)
where
    SMatrix<f64, M, M>: SmallSymmetric,
{
    // Cheap test first: if A − ε²I is positive definite, σ_min > ε and no damping is needed,
    // so the eigenvalues are only computed near a singularity.
    if M > 1 && d.threshold > 0.0 {
        let mut shifted = *a;
        for i in 0..M {
            shifted[(i, i)] -= d.threshold * d.threshold;
        }
        if shifted.cholesky().is_some() {
            return (LAMBDA2_FLOOR, d.threshold);
        }
    }
    let eig_min = smallest_eigenvalue(a);
    let sigma_min = eig_min.max(0.0).sqrt();
    let lambda2 = if sigma_min >= d.threshold || d.threshold <= 0.0 {
        0.0
    } else {
        let r = sigma_min / d.threshold;
        (1.0 - r * r) * d.max * d.max
    };
    (lambda2.max(LAMBDA2_FLOOR), sigma_min)
}

/// The smallest eigenvalue of a symmetric positive semi-definite A, known to be below ε² here.
///
/// Inverse iteration on the Cholesky factor of A: near a singularity λ_min ≪ λ_2, so it converges
/// in a few iterations (error ∝ (λ_min/λ_2)^2k) for ~M² flops each, against ~M³·10 for a full
/// eigen-decomposition. If A is singular to working precision the answer is 0; if the iteration
/// has not settled after [`INVERSE_ITERATIONS`] the full symmetric eigen-decomposition decides.
fn smallest_eigenvalue<const M: usize>(a: &SMatrix<f64, M, M>) -> f64
where
    SMatrix<f64, M, M>: SmallSymmetric,
{
    if M == 1 {
        return a[(0, 0)];
    }
    let Some(chol) = a.cholesky() else {
        return 0.0;
    };
    let trace = a.trace();
    // A fixed start with distinct entries; exact orthogonality to the wanted eigenvector is
    // broken by rounding, and the fallback covers slow convergence.
    let mut v = SMatrix::<f64, M, 1>::from_fn(|i, _| 1.0 + 0.37 * i as f64);
    v /= v.norm();
    let mut mu = f64::INFINITY;
    for _ in 0..INVERSE_ITERATIONS {
        chol.solve_mut(&mut v);
        let norm = v.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return 0.0;
        }
        v /= norm;
        // Rayleigh quotient vᵀAv (an upper bound of λ_min that converges to it).
        let next = (a * v).dot(&v);
        // Converged, relatively, or to within round-off of the block's size (a rank-deficient
        // block has several eigenvalues at ~0 and the quotient only wanders among them).
        if (mu - next).abs() <= 1e-10 * next.abs() + 1e-14 * trace {
            return next;
        }
        mu = next;
    }
    a.min_eigenvalue()
}

/// Iterations of inverse iteration before falling back to the eigen-decomposition.
pub const INVERSE_ITERATIONS: usize = 24;

/// Relative tolerance of the exact path: eigenvalues of J̃J̃ᵀ below this fraction of tr(J Jᵀ)
/// (singular values below 1e-6 of the block's size) are treated as zero.
pub const EXACT_PATH_TOLERANCE: f64 = 1e-12;

/// (J̃J̃ᵀ + λ²I)⁻¹ of one level, applied to M-vectors on the stack.
#[derive(Debug, Clone)]
pub enum GramInverse<const M: usize> {
    /// Cholesky factor of J̃J̃ᵀ + λ²I: the damped inverse.
    Damped(nalgebra::Cholesky<f64, Const<M>>),
    /// Truncated pseudo-inverse of J̃J̃ᵀ: the exact path (λ_max = 0). A floor λ² would turn the
    /// round-off left in a fully dependent block (J̃ ≈ 1e-12) back into an O(1) velocity that
    /// overrides the levels above; dropping those directions keeps them exactly annihilated.
    Truncated(SMatrix<f64, M, M>),
}

impl<const M: usize> GramInverse<M>
where
    SMatrix<f64, M, M>: SmallSymmetric,
{
    /// The inverse of level Gram matrix `a` with damping `lambda2` from [`damping_for`]; on the
    /// exact path (`d.max == 0`) the truncated pseudo-inverse relative to `scale` = tr(J Jᵀ).
    /// `None` only for a non-finite `a`.
    pub fn new(a: SMatrix<f64, M, M>, lambda2: f64, d: Damping, scale: f64) -> Option<Self> {
        if !a.iter().all(|v| v.is_finite()) {
            return None;
        }
        if d.max == 0.0 {
            return Some(Self::Truncated(a.truncated_inverse(
                EXACT_PATH_TOLERANCE * scale.max(f64::MIN_POSITIVE),
            )));
        }
        factor(a, lambda2).map(Self::Damped)
    }

    /// v ← (J̃J̃ᵀ + λ²I)⁻¹ v.
    #[inline]
    pub fn solve_mut(&self, v: &mut SMatrix<f64, M, 1>) {
        match self {
            Self::Damped(c) => c.solve_mut(v),
            Self::Truncated(p) => *v = *p * *v,
        }
    }
}

/// Factor A + λ²I. Returns `None` only if the matrix is not finite.
#[inline]
pub fn factor<const M: usize>(
    mut a: SMatrix<f64, M, M>,
    lambda2: f64,
) -> Option<nalgebra::Cholesky<f64, Const<M>>>
where
    Const<M>: Dim,
{
    for i in 0..M {
        a[(i, i)] += lambda2;
    }
    a.cholesky().or_else(|| {
        // Rounding can leave a rank-deficient A with a tiny negative eigenvalue: damp it harder.
        let bump = 1e-9 * (1.0 + a.trace().abs());
        for i in 0..M {
            a[(i, i)] += bump;
        }
        a.cholesky()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    const D: Damping = Damping {
        max: 0.1,
        threshold: 0.05,
    };

    #[test]
    fn no_damping_away_from_singularity() {
        let a = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 0.25, 2.0)); // σ_min = 0.5
        let (l2, s) = damping_for(&a, D);
        assert_eq!(l2, LAMBDA2_FLOOR);
        assert!(s >= D.threshold);
    }

    #[test]
    fn damping_rises_as_sigma_min_falls() {
        let mut last = 0.0;
        for s in [0.049, 0.03, 0.01, 0.001, 0.0] {
            let a = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, s * s, 4.0));
            let (l2, _) = damping_for(&a, D);
            assert!(l2 > last, "λ² must grow as σ_min falls: {l2} after {last}");
            last = l2;
        }
        assert!((last - 0.01).abs() < 1e-12, "λ reaches λ_max at σ_min = 0");
    }

    #[test]
    fn inverse_iteration_matches_eigen_decomposition() {
        // Near-singular Gram matrices J Jᵀ of random 6×7 blocks with one row nearly dependent.
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for trial in 0..200 {
            let mut j = nalgebra::SMatrix::<f64, 6, 7>::from_fn(|_, _| rnd());
            let eps = 10f64.powi(-(trial % 8));
            for c in 0..7 {
                j[(5, c)] = j[(4, c)] + eps * j[(5, c)];
            }
            let a = j * j.transpose();
            let exact = a.symmetric_eigenvalues().min().max(0.0);
            let fast = smallest_eigenvalue(&a).max(0.0);
            assert!(
                (fast - exact).abs() <= 1e-8 * a.trace() + 1e-6 * exact,
                "trial {trial}: inverse iteration {fast} vs eigen {exact}"
            );
        }
    }

    #[test]
    fn factor_survives_rank_loss() {
        let a = Matrix3::from_element(1.0);
        assert!(factor(a, 0.0).is_some());
    }
}
