//! Discrete-time LQR: the discrete algebraic Riccati equation (DARE) on nalgebra.
//!
//! # Conventions
//! Same as MATLAB / python-control `dlqr(A, B, Q, R, N)`: the law is `u[n] = −K·x[n]`, minimising
//! `J = Σ xᵀQx + uᵀRu + 2xᵀNu` subject to `x[n+1] = A x[n] + B u[n]`. `S` is the stabilising
//! solution of
//!
//! `AᵀSA − S − (AᵀSB + N)(R + BᵀSB)⁻¹(BᵀSA + Nᵀ) + Q = 0`,
//!
//! `K = (R + BᵀSB)⁻¹(BᵀSA + Nᵀ)` and the closed-loop eigenvalues are those of `A − BK`.
//!
//! # Algorithm
//! The cross term is folded in first (`A ← A − BR⁻¹Nᵀ`, `Q ← Q − NR⁻¹Nᵀ`), then the
//! structure-preserving doubling algorithm (SDA, Chu, Fan & Lin 2005) runs on
//! `A₀ = A`, `G₀ = BR⁻¹Bᵀ`, `H₀ = Q`:
//!
//! `W = I + GₖHₖ`, `Aₖ₊₁ = AₖW⁻¹Aₖ`, `Gₖ₊₁ = Gₖ + AₖW⁻¹GₖAₖᵀ`, `Hₖ₊₁ = Hₖ + AₖᵀHₖW⁻¹Aₖ`,
//!
//! with `Hₖ → S` quadratically. The converged `S` is polished by up to two Newton (Hewer) steps
//! (a Stein equation in Kronecker form, for `n ≤ 12`), kept only while the residual falls. If SDA breaks down or does not converge, plain fixed-point Riccati
//! iteration is the fallback ([`Method::FixedPoint`]). The result is always checked: `A − BK` must
//! be Schur stable, otherwise [`LqrError::NoStabilisingSolution`].
//!
//! Inputs are validated first, each failure with its own [`LqrError`]: non-finite entries,
//! dimensions, symmetry, `R > 0`, `Q ≥ 0`, `[[Q, N], [Nᵀ, R]] ≥ 0` and stabilisability of `(A, B)`
//! (PBH test on every eigenvalue with `|λ| ≥ 1`, see [`stabilisable`]).

use nalgebra::{Complex, DMatrix};

/// Which solver produced the result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Structure-preserving doubling.
    Doubling,
    /// Fixed-point Riccati iteration (fallback).
    FixedPoint,
}

/// Result of [`dlqr`].
#[derive(Debug, Clone, PartialEq)]
pub struct Lqr {
    /// Feedback gain (`m × n`), law `u = −K·x`.
    pub k: DMatrix<f64>,
    /// Stabilising DARE solution (`n × n`, symmetric).
    pub s: DMatrix<f64>,
    /// Eigenvalues of `A − BK`.
    pub closed_loop_eigenvalues: Vec<Complex<f64>>,
    /// Solver used.
    pub method: Method,
    /// Iterations of that solver.
    pub iterations: usize,
    /// Relative DARE residual `‖res‖₁ / max(1, ‖S‖₁)`.
    pub residual: f64,
}

/// Errors of [`dlqr`] (each a distinct condition).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LqrError {
    /// An input has NaN or ±∞ entries.
    #[error("{which} contains NaN or infinite entries")]
    NonFinite {
        /// `"A"`, `"B"`, `"Q"`, `"R"` or `"N"`.
        which: &'static str,
    },
    /// Matrices of incompatible shapes.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// `Q` or `R` is not symmetric.
    #[error("{which} is not symmetric (max |{which} − {which}ᵀ| = {asymmetry:e})")]
    NotSymmetric {
        /// `"Q"` or `"R"`.
        which: &'static str,
        /// Largest asymmetry.
        asymmetry: f64,
    },
    /// `R` is not positive definite.
    #[error("R is not positive definite (min eigenvalue {min_eigenvalue:e})")]
    RNotPositiveDefinite {
        /// Smallest eigenvalue of the symmetric part.
        min_eigenvalue: f64,
    },
    /// `Q` is not positive semi-definite.
    #[error("Q is not positive semi-definite (min eigenvalue {min_eigenvalue:e})")]
    QNotPositiveSemiDefinite {
        /// Smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// `[[Q, N], [Nᵀ, R]]` is not positive semi-definite.
    #[error("[[Q, N], [N', R]] is not positive semi-definite (min eigenvalue {min_eigenvalue:e})")]
    CrossTermIndefinite {
        /// Smallest eigenvalue of the block matrix.
        min_eigenvalue: f64,
    },
    /// `(A, B)` is not stabilisable: an eigenvalue with `|λ| ≥ 1` is uncontrollable.
    #[error("(A, B) is not stabilisable: eigenvalue {re} + {im}i (|λ| = {abs}) is uncontrollable")]
    NotStabilisable {
        /// Real part of the offending eigenvalue.
        re: f64,
        /// Imaginary part.
        im: f64,
        /// Modulus.
        abs: f64,
    },
    /// Neither SDA nor the fallback converged.
    #[error("Riccati solver did not converge after {iterations} iterations: {reason}")]
    NoConvergence {
        /// Iterations of the last solver tried.
        iterations: usize,
        /// Why.
        reason: String,
    },
    /// The solvers converged, but not to a stabilising solution (e.g. an unobservable mode of
    /// `(Q, A)` on the unit circle).
    #[error("no stabilising DARE solution: closed-loop spectral radius {spectral_radius}")]
    NoStabilisingSolution {
        /// max |eig(A − BK)| of the best candidate.
        spectral_radius: f64,
    },
}

const SDA_MAX_ITER: usize = 200;
const FIXED_POINT_MAX_ITER: usize = 200_000;

fn check_finite(m: &DMatrix<f64>, which: &'static str) -> Result<(), LqrError> {
    if m.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(LqrError::NonFinite { which })
    }
}

fn norm1(a: &DMatrix<f64>) -> f64 {
    crate::expm::norm1(a)
}

fn symmetrise(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

fn check_symmetric(m: &DMatrix<f64>, which: &'static str) -> Result<DMatrix<f64>, LqrError> {
    let asym = (m - m.transpose()).amax();
    if asym > 1e-10 * m.amax().max(1.0) {
        return Err(LqrError::NotSymmetric {
            which,
            asymmetry: asym,
        });
    }
    Ok(symmetrise(m))
}

fn min_sym_eigenvalue(m: &DMatrix<f64>) -> f64 {
    if m.nrows() == 0 {
        return 0.0;
    }
    m.clone()
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}

/// Eigenvalues of a real square matrix.
pub fn eigenvalues(a: &DMatrix<f64>) -> Vec<Complex<f64>> {
    if a.nrows() == 0 {
        return Vec::new();
    }
    a.clone().complex_eigenvalues().iter().copied().collect()
}

/// Spectral radius `max |λ|`.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    eigenvalues(a).iter().map(|z| z.norm()).fold(0.0, f64::max)
}

/// The first eigenvalue of `A` with `|λ| ≥ 1` that fails the PBH rank test
/// `rank [A − λI, B] = n`, if any. `None` means `(A, B)` is stabilisable.
pub fn uncontrollable_unstable_eigenvalue(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
) -> Option<Complex<f64>> {
    let n = a.nrows();
    let m = b.ncols();
    let scale = norm1(a).max(norm1(b)).max(1.0);
    for lambda in eigenvalues(a) {
        if lambda.norm() < 1.0 - 1e-10 {
            continue;
        }
        let mut pbh = DMatrix::<Complex<f64>>::zeros(n, n + m);
        for i in 0..n {
            for j in 0..n {
                pbh[(i, j)] = Complex::new(a[(i, j)], 0.0);
            }
            pbh[(i, i)] -= lambda;
            for j in 0..m {
                pbh[(i, n + j)] = Complex::new(b[(i, j)], 0.0);
            }
        }
        let sv = pbh.svd(false, false).singular_values;
        let smin = sv.iter().copied().fold(f64::INFINITY, f64::min);
        if smin <= 1e-9 * scale {
            return Some(lambda);
        }
    }
    None
}

/// PBH stabilisability test: every eigenvalue of `A` with `|λ| ≥ 1` is controllable from `B`.
pub fn stabilisable(a: &DMatrix<f64>, b: &DMatrix<f64>) -> bool {
    uncontrollable_unstable_eigenvalue(a, b).is_none()
}

/// `K = (R + BᵀSB)⁻¹(BᵀSA + Nᵀ)`.
fn gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    r: &DMatrix<f64>,
    n: &DMatrix<f64>,
    s: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let bt_s = b.transpose() * s;
    let lhs = r + &bt_s * b;
    let rhs = &bt_s * a + n.transpose();
    let lhs = symmetrise(&lhs);
    match lhs.clone().cholesky() {
        Some(c) => Some(c.solve(&rhs)),
        None => lhs.lu().solve(&rhs),
    }
}

/// Relative DARE residual `‖AᵀSA − S − (AᵀSB + N)K + Q‖₁ / max(1, ‖S‖₁)`.
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    n: Option<&DMatrix<f64>>,
    s: &DMatrix<f64>,
) -> f64 {
    let zero = DMatrix::zeros(a.nrows(), b.ncols());
    let n = n.unwrap_or(&zero);
    let Some(k) = gain(a, b, r, n, s) else {
        return f64::INFINITY;
    };
    let res = a.transpose() * s * a - s - (a.transpose() * s * b + n) * k + q;
    norm1(&res) / norm1(s).max(1.0)
}

/// Residual matrix `AᵀSA − S − (AᵀSB + N)K + Q` and the gain `K` for `S`.
fn residual_matrix(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    n: &DMatrix<f64>,
    s: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let k = gain(a, b, r, n, s)?;
    let res = a.transpose() * s * a - s - (a.transpose() * s * b + n) * &k + q;
    Some((symmetrise(&res), k))
}

/// Largest state dimension for which the Newton refinement (a Kronecker-form Stein solve,
/// `n² × n²`) is attempted.
const REFINE_MAX_N: usize = 12;

/// Newton (Hewer) refinement of a stabilising DARE solution: solve the Stein equation
/// `A_clᵀ E A_cl − E = −Res(S)` for the correction `E` (Kronecker form) and keep `S + E` while the
/// residual decreases. At most two steps; polishes SDA's round-off for ill-conditioned problems.
fn refine(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    n: &DMatrix<f64>,
    mut s: DMatrix<f64>,
) -> DMatrix<f64> {
    let nx = a.nrows();
    if nx > REFINE_MAX_N {
        return s;
    }
    let Some((mut res, mut k)) = residual_matrix(a, b, q, r, n, &s) else {
        return s;
    };
    let mut res_norm = norm1(&res);
    for _ in 0..2 {
        if res_norm == 0.0 {
            break;
        }
        let acl_t = (a - b * &k).transpose();
        let lhs = acl_t.kronecker(&acl_t) - DMatrix::<f64>::identity(nx * nx, nx * nx);
        let rhs = DMatrix::from_column_slice(nx * nx, 1, (-&res).as_slice());
        let Some(e) = lhs.lu().solve(&rhs) else {
            break;
        };
        let e = symmetrise(&DMatrix::from_column_slice(nx, nx, e.as_slice()));
        let cand = &s + e;
        let Some((res2, k2)) = residual_matrix(a, b, q, r, n, &cand) else {
            break;
        };
        let n2 = norm1(&res2);
        if n2.is_nan() || n2 >= res_norm {
            break;
        }
        s = cand;
        res = res2;
        k = k2;
        res_norm = n2;
    }
    s
}

/// Structure-preserving doubling on `(A, G, H)`; returns `(S, iterations)`.
fn sda(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    h: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, usize), String> {
    let n = a.nrows();
    let ident = DMatrix::<f64>::identity(n, n);
    let (mut ak, mut gk, mut hk) = (a.clone(), g.clone(), h.clone());
    for it in 1..=SDA_MAX_ITER {
        let w = &ident + &gk * &hk;
        let lu = w.lu();
        let x1 = lu.solve(&ak).ok_or("singular I + GH")?;
        let x2 = lu.solve(&gk).ok_or("singular I + GH")?;
        let a_next = &ak * &x1;
        let g_next = symmetrise(&(&gk + &ak * x2 * ak.transpose()));
        let h_next = symmetrise(&(&hk + ak.transpose() * &hk * &x1));
        if !(a_next.iter().chain(g_next.iter()).chain(h_next.iter())).all(|x| x.is_finite()) {
            return Err("non-finite iterate".into());
        }
        let change = norm1(&(&h_next - &hk));
        let size = norm1(&h_next);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if change <= 1e-15 * size.max(f64::MIN_POSITIVE) || norm1(&ak) <= 1e-300 {
            return Ok((hk, it));
        }
    }
    Err(format!("SDA: no convergence in {SDA_MAX_ITER} iterations"))
}

/// Fixed-point Riccati iteration (no cross term: it has been folded in).
fn fixed_point(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, usize), String> {
    let zero = DMatrix::zeros(a.nrows(), b.ncols());
    let mut x = q.clone();
    for it in 1..=FIXED_POINT_MAX_ITER {
        let k = gain(a, b, r, &zero, &x).ok_or("singular R + BᵀXB")?;
        let next = symmetrise(&(a.transpose() * &x * a - a.transpose() * &x * b * k + q));
        if !next.iter().all(|v| v.is_finite()) {
            return Err("non-finite iterate".into());
        }
        let change = norm1(&(&next - &x));
        let size = norm1(&next);
        x = next;
        if change <= 1e-15 * size.max(f64::MIN_POSITIVE) {
            return Ok((x, it));
        }
    }
    Err(format!(
        "fixed-point iteration: no convergence in {FIXED_POINT_MAX_ITER} iterations"
    ))
}

/// Discrete LQR, exactly like MATLAB / python-control `dlqr(A, B, Q, R, N)` (see module docs).
///
/// `a`: `n×n`, `b`: `n×m`, `q`: `n×n` symmetric `≥ 0`, `r`: `m×m` symmetric `> 0`,
/// `n`: optional `n×m` cross term.
pub fn dlqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    n: Option<&DMatrix<f64>>,
) -> Result<Lqr, LqrError> {
    check_finite(a, "A")?;
    check_finite(b, "B")?;
    check_finite(q, "Q")?;
    check_finite(r, "R")?;
    if let Some(n) = n {
        check_finite(n, "N")?;
    }
    let nx = a.nrows();
    if a.ncols() != nx || nx == 0 {
        return Err(LqrError::Dimension(format!(
            "A must be square and non-empty, got {}x{}",
            a.nrows(),
            a.ncols()
        )));
    }
    let nu = b.ncols();
    if b.nrows() != nx || nu == 0 {
        return Err(LqrError::Dimension(format!(
            "B must be {nx}xm with m >= 1, got {}x{}",
            b.nrows(),
            b.ncols()
        )));
    }
    if q.shape() != (nx, nx) {
        return Err(LqrError::Dimension(format!(
            "Q must be {nx}x{nx}, got {}x{}",
            q.nrows(),
            q.ncols()
        )));
    }
    if r.shape() != (nu, nu) {
        return Err(LqrError::Dimension(format!(
            "R must be {nu}x{nu}, got {}x{}",
            r.nrows(),
            r.ncols()
        )));
    }
    if let Some(n) = n {
        if n.shape() != (nx, nu) {
            return Err(LqrError::Dimension(format!(
                "N must be {nx}x{nu}, got {}x{}",
                n.nrows(),
                n.ncols()
            )));
        }
    }
    let q = check_symmetric(q, "Q")?;
    let r = check_symmetric(r, "R")?;
    let min_r = min_sym_eigenvalue(&r);
    let r_chol = match r.clone().cholesky() {
        Some(c) if min_r > 0.0 => c,
        _ => {
            return Err(LqrError::RNotPositiveDefinite {
                min_eigenvalue: min_r,
            })
        }
    };
    let min_q = min_sym_eigenvalue(&q);
    if min_q < -1e-12 * q.amax().max(1.0) {
        return Err(LqrError::QNotPositiveSemiDefinite {
            min_eigenvalue: min_q,
        });
    }
    let zero_n = DMatrix::zeros(nx, nu);
    let n_mat = n.unwrap_or(&zero_n);
    if n.is_some() {
        let mut big = DMatrix::<f64>::zeros(nx + nu, nx + nu);
        big.view_mut((0, 0), (nx, nx)).copy_from(&q);
        big.view_mut((0, nx), (nx, nu)).copy_from(n_mat);
        big.view_mut((nx, 0), (nu, nx))
            .copy_from(&n_mat.transpose());
        big.view_mut((nx, nx), (nu, nu)).copy_from(&r);
        let min_big = min_sym_eigenvalue(&big);
        if min_big < -1e-12 * big.amax().max(1.0) {
            return Err(LqrError::CrossTermIndefinite {
                min_eigenvalue: min_big,
            });
        }
    }
    if let Some(lambda) = uncontrollable_unstable_eigenvalue(a, b) {
        return Err(LqrError::NotStabilisable {
            re: lambda.re,
            im: lambda.im,
            abs: lambda.norm(),
        });
    }

    // Fold in the cross term.
    let rinv_nt = r_chol.solve(&n_mat.transpose()); // R⁻¹Nᵀ
    let at = a - b * &rinv_nt;
    let qt = symmetrise(&(&q - n_mat * &rinv_nt));
    let g = symmetrise(&(b * r_chol.solve(&b.transpose())));

    let finish = |s: DMatrix<f64>, method: Method, iterations: usize| -> Result<Lqr, f64> {
        let s = refine(a, b, &q, &r, n_mat, s);
        let k = gain(a, b, &r, n_mat, &s).ok_or(f64::INFINITY)?;
        let cl = a - b * &k;
        let eig = eigenvalues(&cl);
        let rho = eig.iter().map(|z| z.norm()).fold(0.0, f64::max);
        if rho.is_nan() || rho >= 1.0 {
            return Err(rho);
        }
        let residual = dare_residual(a, b, &q, &r, Some(n_mat), &s);
        Ok(Lqr {
            k,
            s,
            closed_loop_eigenvalues: eig,
            method,
            iterations,
            residual,
        })
    };

    let mut worst_rho = f64::NAN;
    let sda_reason = match sda(&at, &g, &qt) {
        Ok((s, it)) => match finish(s, Method::Doubling, it) {
            Ok(l) => return Ok(l),
            Err(rho) => {
                worst_rho = rho;
                format!("SDA converged to a non-stabilising solution (rho = {rho})")
            }
        },
        Err(e) => e,
    };
    match fixed_point(&at, b, &qt, &r) {
        Ok((s, it)) => match finish(s, Method::FixedPoint, it) {
            Ok(l) => Ok(l),
            Err(rho) => Err(LqrError::NoStabilisingSolution {
                spectral_radius: if worst_rho.is_nan() {
                    rho
                } else {
                    worst_rho.min(rho)
                },
            }),
        },
        Err(e) => {
            if worst_rho.is_finite() {
                Err(LqrError::NoStabilisingSolution {
                    spectral_radius: worst_rho,
                })
            } else {
                Err(LqrError::NoConvergence {
                    iterations: FIXED_POINT_MAX_ITER,
                    reason: format!("{sda_reason}; {e}"),
                })
            }
        }
    }
}

#[cfg(test)]
mod tests;
