//! Unit tests of `lqr`, beside it (`lqr.rs` declares `mod tests;`).

use super::*;
use crate::model::{Plant, DEFAULT_PERIOD_S};

fn m(r: usize, c: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(r, c, v)
}

fn qc() -> DMatrix<f64> {
    m(2, 2, &[1.0, 0.0, 0.0, 0.0])
}

fn one() -> DMatrix<f64> {
    m(1, 1, &[1.0])
}

/// Small deterministic generator (SplitMix64) so the tests need no extra crates.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn mat(&mut self, r: usize, c: usize) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| self.next())
    }
}

#[test]
fn normalised_ankle_known_gain() {
    let d = Plant::ankle_normalised()
        .discretise(DEFAULT_PERIOD_S)
        .unwrap();
    let l = dlqr(&d.a_dyn(), &d.b_dyn(), &qc(), &one(), None).unwrap();
    assert_eq!(l.method, Method::Doubling);
    assert!((l.k[(0, 0)] - 2.36336).abs() < 5e-6, "{}", l.k);
    assert!((l.k[(0, 1)] - 2.15780).abs() < 5e-6, "{}", l.k);
    // python-control 0.10.2: K = [2.3633585, 2.15779753], |eig| = 0.96404004 (double).
    assert!((l.k[(0, 0)] - 2.363_358_5).abs() < 1e-7);
    assert!((l.k[(0, 1)] - 2.157_797_53).abs() < 1e-8);
    for z in &l.closed_loop_eigenvalues {
        assert!((z.norm() - 0.964_040_04).abs() < 1e-8);
    }
    assert!(l.residual < 1e-12, "residual {}", l.residual);
}

#[test]
fn physical_ankle_gain_and_paper_gain() {
    let d = Plant::ankle_physical()
        .discretise(DEFAULT_PERIOD_S)
        .unwrap();
    let l = dlqr(&d.a_dyn(), &d.b_dyn(), &qc(), &one(), None).unwrap();
    assert!((l.k[(0, 0)] - 18.692_054_64).abs() < 1e-6, "{}", l.k);
    assert!((l.k[(0, 1)] - 5.960_980_61).abs() < 1e-7, "{}", l.k);
    // The paper's K = [320, 25] on the physical ankle: |eig| ≈ 0.586.
    let k = m(1, 2, &[320.0, 25.0]);
    let rho = spectral_radius(&(d.a_dyn() - d.b_dyn() * k));
    assert!((rho - 0.585_739_93).abs() < 1e-7, "{rho}");
}

#[test]
fn dare_residual_random_systems() {
    let mut rng = Rng(7);
    for case in 0..40 {
        let nx = 2 + case % 3;
        let nu = 1 + case % 2;
        let a = rng.mat(nx, nx) * 1.2;
        let b = rng.mat(nx, nu);
        let l = rng.mat(nx + nu, nx + nu);
        let w = &l * l.transpose() + DMatrix::identity(nx + nu, nx + nu) * 0.1;
        let q = w.view((0, 0), (nx, nx)).into_owned();
        let r = w.view((nx, nx), (nu, nu)).into_owned();
        let n = w.view((0, nx), (nx, nu)).into_owned();
        for cross in [None, Some(&n)] {
            let sol = dlqr(&a, &b, &q, &r, cross).unwrap();
            assert!(
                sol.residual < 1e-12,
                "case {case}: residual {} S {} rhoA {} it {} {:?}",
                sol.residual,
                sol.s.amax(),
                spectral_radius(&a),
                sol.iterations,
                sol.method
            );
            assert!(dare_residual(&a, &b, &q, &r, cross, &sol.s) < 1e-12);
            assert!(sol.closed_loop_eigenvalues.iter().all(|z| z.norm() < 1.0));
            assert!((&sol.s - sol.s.transpose()).amax() < 1e-12 * sol.s.amax());
        }
    }
}

#[test]
fn sda_agrees_with_fixed_point() {
    let d = Plant::ankle_physical()
        .discretise(DEFAULT_PERIOD_S)
        .unwrap();
    let (a, b) = (d.a_dyn(), d.b_dyn());
    let q = m(2, 2, &[2.0, 0.3, 0.3, 1.0]);
    let r = m(1, 1, &[0.5]);
    let s1 = sda(&a, &(&b * b.transpose() / 0.5), &q).unwrap().0;
    let s2 = fixed_point(&a, &b, &q, &r).unwrap().0;
    assert!((&s1 - &s2).amax() < 1e-9 * s1.amax(), "{s1} vs {s2}");
}

#[test]
fn cross_term_matches_transformed_problem() {
    let a = m(2, 2, &[1.1, 0.2, -0.1, 0.9]);
    let b = m(2, 1, &[0.0, 1.0]);
    let q = m(2, 2, &[2.0, 0.0, 0.0, 1.0]);
    let r = m(1, 1, &[1.0]);
    let n = m(2, 1, &[0.5, 0.1]);
    let with = dlqr(&a, &b, &q, &r, Some(&n)).unwrap();
    // Equivalent problem without N: u = v − R⁻¹Nᵀx.
    let at = &a - &b * n.transpose();
    let qt = &q - &n * n.transpose();
    let without = dlqr(&at, &b, &qt, &r, None).unwrap();
    assert!((&with.s - &without.s).amax() < 1e-12);
    assert!((&with.k - (&without.k + n.transpose())).amax() < 1e-12);
}

#[test]
fn falling_body_and_neutral_modes() {
    let d = Plant::FallingBody { b: -1.0 }
        .discretise(DEFAULT_PERIOD_S)
        .unwrap();
    let l = dlqr(&d.a_dyn(), &d.b_dyn(), &qc(), &one(), None).unwrap();
    assert!(l.residual < 1e-12);
    // Sign of b flips the sign of K.
    let d2 = Plant::FallingBody { b: 1.0 }
        .discretise(DEFAULT_PERIOD_S)
        .unwrap();
    let l2 = dlqr(&d2.a_dyn(), &d2.b_dyn(), &qc(), &one(), None).unwrap();
    assert!((&l.k + &l2.k).amax() < 1e-10);
    // Q = 0 on a double integrator: the unit-circle modes are unobservable, no stabilising
    // solution exists.
    let err = dlqr(
        &d2.a_dyn(),
        &d2.b_dyn(),
        &DMatrix::zeros(2, 2),
        &one(),
        None,
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            LqrError::NoStabilisingSolution { .. } | LqrError::NoConvergence { .. }
        ),
        "{err}"
    );
}

#[test]
fn error_cases() {
    let a = m(2, 2, &[1.0, 0.1, 0.0, 1.0]);
    let b = m(2, 1, &[0.0, 0.1]);
    let q = qc();
    let r = one();
    let mut bad = a.clone();
    bad[(1, 1)] = f64::NAN;
    assert_eq!(
        dlqr(&bad, &b, &q, &r, None),
        Err(LqrError::NonFinite { which: "A" })
    );
    let inf = m(1, 1, &[f64::INFINITY]);
    assert_eq!(
        dlqr(&a, &b, &q, &inf, None),
        Err(LqrError::NonFinite { which: "R" })
    );
    assert!(matches!(
        dlqr(&a, &m(3, 1, &[0.0; 3]), &q, &r, None),
        Err(LqrError::Dimension(_))
    ));
    assert!(matches!(
        dlqr(&a, &b, &q, &m(2, 2, &[1.0, 0.0, 0.0, 1.0]), None),
        Err(LqrError::Dimension(_))
    ));
    assert!(matches!(
        dlqr(&a, &b, &q, &r, Some(&m(1, 2, &[0.0, 0.0]))),
        Err(LqrError::Dimension(_))
    ));
    assert!(matches!(
        dlqr(&a, &b, &q, &m(1, 1, &[0.0]), None),
        Err(LqrError::RNotPositiveDefinite { .. })
    ));
    assert!(matches!(
        dlqr(&a, &b, &q, &m(1, 1, &[-1.0]), None),
        Err(LqrError::RNotPositiveDefinite { .. })
    ));
    assert!(matches!(
        dlqr(&a, &b, &m(2, 2, &[1.0, 0.0, 0.0, -0.1]), &r, None),
        Err(LqrError::QNotPositiveSemiDefinite { .. })
    ));
    assert!(matches!(
        dlqr(&a, &b, &m(2, 2, &[1.0, 0.5, 0.0, 1.0]), &r, None),
        Err(LqrError::NotSymmetric { which: "Q", .. })
    ));
    assert!(matches!(
        dlqr(&a, &b, &q, &r, Some(&m(2, 1, &[2.0, 0.0]))),
        Err(LqrError::CrossTermIndefinite { .. })
    ));
    // Unstable uncontrollable mode: x2 grows and B does not reach it.
    let a_unst = m(2, 2, &[0.5, 0.0, 0.0, 1.2]);
    let b_unst = m(2, 1, &[1.0, 0.0]);
    match dlqr(&a_unst, &b_unst, &q, &r, None) {
        Err(LqrError::NotStabilisable { abs, .. }) => assert!((abs - 1.2).abs() < 1e-12),
        other => panic!("{other:?}"),
    }
    assert!(!stabilisable(&a_unst, &b_unst));
    // Stable uncontrollable mode is fine.
    let a_st = m(2, 2, &[1.2, 0.0, 0.0, 0.5]);
    assert!(stabilisable(&a_st, &b_unst));
    assert!(dlqr(&a_st, &b_unst, &q, &r, None).is_ok());
    // Complex unstable pair, controllable.
    let rot = m(2, 2, &[1.0, -0.5, 0.5, 1.0]);
    assert!(stabilisable(&rot, &b));
}
