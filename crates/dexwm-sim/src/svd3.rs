//! Singular value decomposition of 3 × 3 matrices for the MPM's plasticity:
//! `A = U Σ Vᵀ` with `U` and `V` rotations (determinant +1) and
//! `σ₀ ≥ σ₁ ≥ |σ₂|`, the last one negative where `det A < 0` (an inverted
//! element), the convention of the MPM literature (McAdams et al. 2011).
//!
//! Why not nalgebra's `svd`: it is general (Householder tridiagonalisation and
//! implicit QR of `AᵀA`, then a fold of reflections into the factors) and took
//! half of every MPM substep. Here cyclic Jacobi rotations diagonalise `AᵀA`
//! (a handful of sweeps converge in `f32`), and Givens rotations take the QR
//! of `AV`, which gives `U` and `Σ` without dividing by small singular values.

use nalgebra::{Matrix3, Vector3};

/// Jacobi sweeps at most; 3 × 3 matrices converge in 3 to 5 in `f32`.
const MAX_SWEEPS: usize = 8;

/// Matrices decomposed together by [`svd3_lanes`]: one SIMD register of `f32` on AVX2.
pub const LANES: usize = 8;

/// `(U, σ, V)` with `A = U diag(σ) Vᵀ`, `U` and `V` proper rotations,
/// `σ₀ ≥ σ₁ ≥ |σ₂|` and `sign(σ₂) = sign(det A)`. One matrix costs as much as
/// [`LANES`] (it runs [`svd3_lanes`] with identities beside it): batch where
/// there are many.
pub fn svd3(a: &Matrix3<f32>) -> (Matrix3<f32>, Vector3<f32>, Matrix3<f32>) {
    let mut batch = [Matrix3::identity(); LANES];
    batch[0] = *a;
    let d = svd3_lanes(&batch);
    (d.u[0], d.sigma[0], d.v[0])
}

/// The decompositions of [`svd3_lanes`], lane by lane: `a[l] = u[l] diag(sigma[l]) v[l]ᵀ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Svd3Lanes {
    /// Left rotations.
    pub u: [Matrix3<f32>; LANES],
    /// Singular values, decreasing, the last one signed.
    pub sigma: [Vector3<f32>; LANES],
    /// Right rotations.
    pub v: [Matrix3<f32>; LANES],
}

/// One `f32` per lane.
type Lanes = [f32; LANES];
/// A 3-vector per lane (a row or a column of a matrix).
type Lanes3 = [Lanes; 3];

/// [`svd3`] of [`LANES`] matrices at once. Each Jacobi or Givens rotation is a
/// chain of a division and square roots; one matrix at a time waits on that
/// chain, so the same steps run over all lanes side by side. Every step takes
/// its rows and columns as separate borrows, so the compiler sees that lanes
/// are independent and vectorises the loops over them; decisions are selects.
pub fn svd3_lanes(a: &[Matrix3<f32>; LANES]) -> Svd3Lanes {
    // Entry (r, c) of every lane's A, and of AᵀA.
    let at = |r: usize, c: usize| -> Lanes { std::array::from_fn(|l| a[l][(r, c)]) };
    let m: [[Lanes; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| at(r, c)));
    let sym = |r: usize, c: usize| -> Lanes {
        std::array::from_fn(|l| m[0][r][l] * m[0][c][l] + m[1][r][l] * m[1][c][l] + m[2][r][l] * m[2][c][l])
    };
    let (mut s00, mut s11, mut s22) = (sym(0, 0), sym(1, 1), sym(2, 2));
    let (mut s01, mut s02, mut s12) = (sym(0, 1), sym(0, 2), sym(1, 2));
    // Columns of V, each as three rows of lanes.
    let unit = |k: usize| -> Lanes3 { std::array::from_fn(|r| [if r == k { 1.0 } else { 0.0 }; LANES]) };
    let (mut v0, mut v1, mut v2) = (unit(0), unit(1), unit(2));
    for _ in 0..MAX_SWEEPS {
        let converged = (0..LANES).all(|l| {
            let off = s01[l] * s01[l] + s02[l] * s02[l] + s12[l] * s12[l];
            let scale = (s00[l] + s11[l] + s22[l]).abs().max(f32::MIN_POSITIVE);
            off <= (1e-6 * scale) * (1e-6 * scale)
        });
        if converged {
            break;
        }
        jacobi(&mut s00, &mut s11, &mut s01, &mut s02, &mut s12, &mut v0, &mut v1);
        jacobi(&mut s00, &mut s22, &mut s02, &mut s01, &mut s12, &mut v0, &mut v2);
        jacobi(&mut s11, &mut s22, &mut s12, &mut s01, &mut s02, &mut v1, &mut v2);
    }
    // Eigenvalues of AᵀA in decreasing order; each swap of two columns of V
    // negates one of them so that V stays a rotation.
    let (mut l0, mut l1, mut l2) = (s00, s11, s22);
    sort_pair(&mut l0, &mut l1, &mut v0, &mut v1);
    sort_pair(&mut l0, &mut l2, &mut v0, &mut v2);
    sort_pair(&mut l1, &mut l2, &mut v1, &mut v2);
    // B = AV has orthogonal columns of norms σ; its QR by Givens rotations is U Σ.
    // Rows of B and columns of U, as lanes.
    let b_row = |r: usize| -> Lanes3 {
        let row = &m[r];
        std::array::from_fn(|c| {
            let col = [&v0, &v1, &v2][c];
            std::array::from_fn(|l| row[0][l] * col[0][l] + row[1][l] * col[1][l] + row[2][l] * col[2][l])
        })
    };
    let (mut b0, mut b1, mut b2) = (b_row(0), b_row(1), b_row(2));
    let (mut u0, mut u1, mut u2) = (unit(0), unit(1), unit(2));
    givens(&mut b0, &mut b1, 0, &mut u0, &mut u1);
    givens(&mut b0, &mut b2, 0, &mut u0, &mut u2);
    givens(&mut b1, &mut b2, 1, &mut u1, &mut u2);
    let from_columns = |c: [&Lanes3; 3], l: usize| Matrix3::from_fn(|r, k| c[k][r][l]);
    Svd3Lanes {
        u: std::array::from_fn(|l| from_columns([&u0, &u1, &u2], l)),
        sigma: std::array::from_fn(|l| Vector3::new(b0[0][l], b1[1][l], b2[2][l])),
        v: std::array::from_fn(|l| from_columns([&v0, &v1, &v2], l)),
    }
}

/// The Jacobi rotation in the (p, q) plane that zeroes `apq` of a symmetric
/// matrix (`r` is the third index), accumulated into V's columns p and q.
#[inline(always)]
fn jacobi(
    app: &mut Lanes,
    aqq: &mut Lanes,
    apq: &mut Lanes,
    arp: &mut Lanes,
    arq: &mut Lanes,
    vp: &mut Lanes3,
    vq: &mut Lanes3,
) {
    let mut c = [0.0; LANES];
    let mut sn = [0.0; LANES];
    for l in 0..LANES {
        let theta = (aqq[l] - app[l]) / (2.0 * apq[l]);
        // The smaller root of t² + 2θt − 1 = 0; θ = ±∞ (θ² overflowing) gives t = 0.
        let root = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
        let t = if apq[l] == 0.0 { 0.0 } else { root };
        c[l] = 1.0 / (t * t + 1.0).sqrt();
        sn[l] = t * c[l];
        app[l] -= t * apq[l];
        aqq[l] += t * apq[l];
        apq[l] = 0.0;
        let (rp, rq) = (arp[l], arq[l]);
        arp[l] = c[l] * rp - sn[l] * rq;
        arq[l] = sn[l] * rp + c[l] * rq;
    }
    for (p, q) in vp.iter_mut().zip(vq.iter_mut()) {
        for l in 0..LANES {
            let (x, y) = (p[l], q[l]);
            p[l] = c[l] * x - sn[l] * y;
            q[l] = sn[l] * x + c[l] * y;
        }
    }
}

/// Orders two eigenvalues decreasingly, swapping their eigenvectors (one negated).
#[inline(always)]
fn sort_pair(li: &mut Lanes, lj: &mut Lanes, vi: &mut Lanes3, vj: &mut Lanes3) {
    let swap: [bool; LANES] = std::array::from_fn(|l| lj[l] > li[l]);
    for l in 0..LANES {
        let (x, y) = (li[l], lj[l]);
        li[l] = if swap[l] { y } else { x };
        lj[l] = if swap[l] { x } else { y };
    }
    for (ri, rj) in vi.iter_mut().zip(vj.iter_mut()) {
        for l in 0..LANES {
            let (x, y) = (ri[l], rj[l]);
            ri[l] = if swap[l] { y } else { x };
            rj[l] = if swap[l] { -x } else { y };
        }
    }
}

/// The Givens rotation of rows p and q of B that zeroes `bq[col]`, its
/// transpose accumulated into U's columns p and q so that U B stays the same.
#[inline(always)]
fn givens(bp: &mut Lanes3, bq: &mut Lanes3, col: usize, up: &mut Lanes3, uq: &mut Lanes3) {
    let mut c = [1.0; LANES];
    let mut sn = [0.0; LANES];
    for l in 0..LANES {
        let (x, y) = (bp[col][l], bq[col][l]);
        let r2 = x * x + y * y;
        // A zero column (r2 = 0) needs no rotation: c = 1, s = 0.
        let inv = 1.0 / r2.sqrt();
        c[l] = if r2 > f32::MIN_POSITIVE { x * inv } else { 1.0 };
        sn[l] = if r2 > f32::MIN_POSITIVE { y * inv } else { 0.0 };
    }
    for rows in [(bp, bq), (up, uq)] {
        for (p, q) in rows.0.iter_mut().zip(rows.1.iter_mut()) {
            for l in 0..LANES {
                let (x, y) = (p[l], q[l]);
                p[l] = c[l] * x + sn[l] * y;
                q[l] = c[l] * y - sn[l] * x;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The matrices an MPM meets: rotations times stretches near 1, strong
    /// compression, near-rank-deficient ones, inversions, and random ones.
    fn cases() -> Vec<Matrix3<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut out = vec![
            Matrix3::identity(),
            Matrix3::zeros(),
            Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)),
            Matrix3::from_diagonal(&Vector3::new(0.05, 2.0, 1.0)),
            Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 1.0, 0.0, 1.0), // rank 2
            Matrix3::new(1.0, 1e-4, 0.0, 0.0, 1.0, 1e-4, 0.0, 0.0, 1.0),
        ];
        for k in 0..2000 {
            let rot = nalgebra::Rotation3::new(Vector3::new(
                rng.random_range(-3.0..3.0f32),
                rng.random_range(-3.0..3.0f32),
                rng.random_range(-3.0..3.0f32),
            ));
            let m = match k % 4 {
                0 => Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0f32)),
                1 => Matrix3::identity() + Matrix3::from_fn(|_, _| rng.random_range(-1e-3..1e-3f32)),
                2 => Matrix3::from_diagonal(&Vector3::from_fn(|_, _| rng.random_range(0.05..3.0f32))),
                _ => Matrix3::from_diagonal(&Vector3::new(
                    rng.random_range(0.5..1.5f32),
                    rng.random_range(0.5..1.5f32),
                    rng.random_range(-0.3..0.3f32),
                )),
            };
            out.push(rot.matrix() * m * nalgebra::Rotation3::new(Vector3::new(0.3, -1.1, 0.7)).matrix());
        }
        out
    }

    #[test]
    fn factors_are_rotations_that_reconstruct_the_matrix() {
        for a in cases() {
            let (u, sigma, v) = svd3(&a);
            let back = u * Matrix3::from_diagonal(&sigma) * v.transpose();
            let norm = a.norm().max(1.0);
            assert!((back - a).norm() <= 2e-5 * norm, "{a}: rebuilt {back}");
            for m in [u, v] {
                assert!((m.transpose() * m - Matrix3::identity()).norm() < 2e-5, "{a}: not orthogonal: {m}");
                assert!((m.determinant() - 1.0).abs() < 2e-5, "{a}: not a rotation: {m}");
            }
            assert!(sigma[0] >= sigma[1] - 1e-6 && sigma[1] >= sigma[2].abs() - 1e-5, "{a}: order {sigma}");
        }
    }

    #[test]
    fn singular_values_match_nalgebra_with_the_sign_of_the_determinant() {
        for a in cases() {
            let (_, sigma, _) = svd3(&a);
            let reference = a.svd(false, false).singular_values;
            let mut sorted: Vec<f32> = reference.iter().copied().collect();
            sorted.sort_by(|x, y| y.total_cmp(x));
            let sign = if a.determinant() < 0.0 { -1.0 } else { 1.0 };
            let expect = Vector3::new(sorted[0], sorted[1], sign * sorted[2]);
            let tol = 2e-5 * sorted[0].max(1.0);
            // An exactly singular matrix may carry either sign on its zero singular value.
            let ok = (sigma - expect).abs().max() <= tol
                || (sorted[2] <= tol && (sigma.xy() - expect.xy()).abs().max() <= tol && sigma[2].abs() <= tol);
            assert!(ok, "{a}: {sigma} against nalgebra {expect}");
        }
    }

    /// The polar rotation `U Vᵀ`, which the MPM's corotated stress uses, is unique
    /// for a matrix of full rank however close its singular values are.
    #[test]
    fn polar_rotation_matches_nalgebra() {
        for a in cases() {
            let det = a.determinant();
            if det < 1e-3 {
                continue;
            }
            let (u, _, v) = svd3(&a);
            let svd = a.svd(true, true);
            let reference = svd.u.unwrap() * svd.v_t.unwrap();
            assert!((u * v.transpose() - reference).norm() < 1e-3, "{a}");
        }
    }
}
