//! Matrix exponential.
//!
//! [`expm`] uses scaling and squaring with the degree-13 diagonal Padé approximant (Higham 2005,
//! "The scaling and squaring method for the matrix exponential revisited", algorithm 2.3 without
//! the lower-degree shortcuts): `A` is scaled by `2^-s` so that `‖A‖₁ 2^-s ≤ θ₁₃ = 5.37`, the
//! approximant `r₁₃(A/2^s) = (V − U)⁻¹(V + U)` is evaluated with six matrix products and one LU
//! solve, and the result is squared `s` times. For the small, well-scaled matrices of this crate
//! (`‖A h‖₁ ≪ 1`) the error is at the level of the unit round-off; the unit tests compare against
//! closed forms and a Taylor series.

use nalgebra::DMatrix;

/// Padé(13) coefficients b₀..b₁₃ (Higham 2005, table 10.4 of "Functions of Matrices").
const B13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// θ₁₃: the largest 1-norm for which the unscaled Padé(13) approximant is accurate to round-off.
const THETA13: f64 = 5.371_920_351_148_152;

/// Why the exponential could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExpmError {
    /// The argument is not square.
    #[error("matrix exponential needs a square matrix, got {rows}x{cols}")]
    NotSquare {
        /// Rows of the argument.
        rows: usize,
        /// Columns of the argument.
        cols: usize,
    },
    /// The argument contains NaN or ±∞.
    #[error("matrix exponential of a matrix with NaN or infinite entries")]
    NonFinite,
    /// `V − U` was singular (only possible for absurd inputs).
    #[error("matrix exponential failed: singular Padé denominator")]
    Singular,
}

/// Induced 1-norm (maximum absolute column sum).
pub fn norm1(a: &DMatrix<f64>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// `e^A` by scaling and squaring with the Padé(13) approximant (see the module docs).
pub fn expm(a: &DMatrix<f64>) -> Result<DMatrix<f64>, ExpmError> {
    let (n, m) = a.shape();
    if n != m {
        return Err(ExpmError::NotSquare { rows: n, cols: m });
    }
    if a.iter().any(|x| !x.is_finite()) {
        return Err(ExpmError::NonFinite);
    }
    if n == 0 {
        return Ok(DMatrix::zeros(0, 0));
    }
    let norm = norm1(a);
    let s: i32 = if norm > THETA13 {
        (norm / THETA13).log2().ceil().max(0.0) as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-s);
    let ident = DMatrix::<f64>::identity(n, n);
    let a2 = &a * &a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let b = &B13;
    let u_inner = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9])
        + &a6 * b[7]
        + &a4 * b[5]
        + &a2 * b[3]
        + &ident * b[1];
    let u = &a * u_inner;
    let v = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8])
        + &a6 * b[6]
        + &a4 * b[4]
        + &a2 * b[2]
        + &ident * b[0];
    let p = &v + &u;
    let q = &v - &u;
    let mut r = q.lu().solve(&p).ok_or(ExpmError::Singular)?;
    for _ in 0..s {
        r = &r * &r;
    }
    if r.iter().any(|x| !x.is_finite()) {
        return Err(ExpmError::NonFinite);
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn taylor(a: &DMatrix<f64>, terms: usize) -> DMatrix<f64> {
        let n = a.nrows();
        let mut sum = DMatrix::identity(n, n);
        let mut term = DMatrix::identity(n, n);
        for k in 1..terms {
            term = &term * a / k as f64;
            sum += &term;
        }
        sum
    }

    #[test]
    fn rotation_and_hyperbolic_closed_forms() {
        // exp([[0, t], [-t, 0]]) = [[cos, sin], [-sin, cos]]; large t forces squaring.
        for &t in &[1e-3, 0.5, 3.0, 25.0] {
            let a = DMatrix::from_row_slice(2, 2, &[0.0, t, -t, 0.0]);
            let e = expm(&a).unwrap();
            let want = DMatrix::from_row_slice(2, 2, &[t.cos(), t.sin(), -t.sin(), t.cos()]);
            assert!((e - want).amax() < 1e-12 * (1.0 + t), "t = {t}");
        }
        // exp([[0, t], [t, 0]]) = [[cosh, sinh], [sinh, cosh]]
        for &t in &[1e-2, 1.0, 8.0] {
            let a = DMatrix::from_row_slice(2, 2, &[0.0, t, t, 0.0]);
            let e = expm(&a).unwrap();
            let want = DMatrix::from_row_slice(2, 2, &[t.cosh(), t.sinh(), t.sinh(), t.cosh()]);
            assert!(((e - &want).amax() / want.amax()) < 1e-13, "t = {t}");
        }
    }

    #[test]
    fn nilpotent_and_series() {
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        let e = expm(&a).unwrap();
        let want = DMatrix::from_row_slice(3, 3, &[1.0, 1.0, 0.5, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0]);
        assert!((e - want).amax() < 1e-15);
        let b = DMatrix::from_row_slice(3, 3, &[0.1, -0.3, 0.2, 0.05, -0.2, 0.4, -0.1, 0.3, 0.15]);
        assert!((expm(&b).unwrap() - taylor(&b, 40)).amax() < 1e-15);
    }

    #[test]
    fn errors() {
        assert!(matches!(
            expm(&DMatrix::zeros(2, 3)),
            Err(ExpmError::NotSquare { rows: 2, cols: 3 })
        ));
        let mut a = DMatrix::zeros(2, 2);
        a[(0, 1)] = f64::NAN;
        assert_eq!(expm(&a), Err(ExpmError::NonFinite));
    }
}
