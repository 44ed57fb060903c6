//! Exact assignment against brute force, warm starts, Chamfer against brute force.
#![allow(clippy::unwrap_used)]

use dexwm_plan::{chamfer, cost_matrix, emd, solve};
use rand::{RngExt, SeedableRng};

fn cloud(rng: &mut impl rand::Rng, n: usize) -> Vec<[f32; 3]> {
    (0..n).map(|_| [rng.random::<f32>() * 0.05, rng.random::<f32>() * 0.05, rng.random::<f32>() * 0.04]).collect()
}

fn brute_force(cost: &[f64], n: usize) -> f64 {
    fn rec(cost: &[f64], n: usize, row: usize, used: &mut Vec<bool>) -> f64 {
        if row == n {
            return 0.0;
        }
        let mut best = f64::INFINITY;
        for j in 0..n {
            if !used[j] {
                used[j] = true;
                best = best.min(cost[row * n + j] + rec(cost, n, row + 1, used));
                used[j] = false;
            }
        }
        best
    }
    rec(cost, n, 0, &mut vec![false; n])
}

#[test]
fn assignment_is_optimal_on_random_tied_and_duplicate_costs() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    for trial in 0..300 {
        let n = 1 + trial % 7;
        let cost: Vec<f64> = match trial % 3 {
            0 => (0..n * n).map(|_| rng.random::<f64>()).collect(),
            1 => (0..n * n).map(|_| rng.random_range(0..3) as f64).collect(), // many ties
            _ => (0..n * n).map(|k| ((k / n) % 2) as f64 + rng.random_range(0..2) as f64 * 0.5).collect(), // duplicate rows
        };
        let sol = solve(&cost, n, None).unwrap();
        let mut cols = sol.row_to_col.clone();
        cols.sort();
        assert_eq!(cols, (0..n).collect::<Vec<_>>(), "a permutation");
        assert!(
            (sol.cost - brute_force(&cost, n)).abs() < 1e-9,
            "trial {trial}: {} vs {}",
            sol.cost,
            brute_force(&cost, n)
        );
    }
}

#[test]
fn warm_starts_reach_the_same_optimum() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let (a, b) = (cloud(&mut rng, 300), cloud(&mut rng, 300));
    let (cold_cost, cold) = emd(&a, &b, None).unwrap();
    // The next MPC iteration: the prediction moved a little.
    let a2: Vec<[f32; 3]> =
        a.iter().map(|p| [p[0] + rng.random::<f32>() * 1e-3, p[1], p[2] - rng.random::<f32>() * 1e-3]).collect();
    let (fresh, _) = emd(&a2, &b, None).unwrap();
    let (warm, _) = emd(&a2, &b, Some(&cold)).unwrap();
    assert!((fresh - warm).abs() <= 1e-6 * fresh, "{fresh} vs {warm}");
    // The same problem warm-started from its own solution is unchanged.
    let (again, sol) = emd(&a, &b, Some(&cold)).unwrap();
    assert_eq!((again, &sol.row_to_col), (cold_cost, &cold.row_to_col));
}

#[test]
fn chamfer_matches_brute_force_and_inputs_are_checked() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    // All pairs below 800 x 800 (with and without lane padding), the grid index above.
    for (na, nb) in [(300, 300), (17, 250), (1, 5), (7, 3), (1000, 900)] {
        let (a, b) = (cloud(&mut rng, na), cloud(&mut rng, nb));
        let mut c = Vec::new();
        cost_matrix(&a, &b, &mut c);
        let ab: f64 =
            (0..na).map(|i| (0..nb).map(|j| c[i * nb + j]).fold(f64::INFINITY, f64::min)).sum::<f64>() / na as f64;
        let ba: f64 =
            (0..nb).map(|j| (0..na).map(|i| c[i * nb + j]).fold(f64::INFINITY, f64::min)).sum::<f64>() / nb as f64;
        let ours = chamfer(&a, &b).unwrap() as f64;
        assert!((ours - (ab + ba)).abs() < 1e-6 * (ab + ba), "{ours} vs {}", ab + ba);
    }
    assert!(chamfer(&[], &[[0.0; 3]]).is_err());
    assert!(emd(&[[0.0; 3]], &[[0.0; 3], [1.0; 3]], None).unwrap_err().to_string().contains("equal size"));
    assert!(emd(&[[f32::NAN, 0.0, 0.0]], &[[0.0; 3]], None).unwrap_err().to_string().contains("not finite"));
}

/// The cost matrix and the EMD of two 300-point clouds at every instruction-set
/// level the host supports equal the scalar path's.
#[test]
fn every_supported_simd_level_gives_the_scalar_emd() {
    use dexwm_graph::simd::{Level, with_level};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let (a, b) = (cloud(&mut rng, 300), cloud(&mut rng, 300));
    let at = |level: Level| {
        with_level(level, || {
            let mut m = Vec::new();
            cost_matrix(&a, &b, &mut m);
            let (e, assignment) = emd(&a, &b, None).unwrap();
            (m, e, assignment)
        })
    };
    let scalar = at(Level::Scalar);
    for level in Level::supported() {
        let (m, e, assignment) = at(level);
        let worst = m.iter().zip(&scalar.0).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(worst <= 1e-9, "{level:?}: cost matrix differs by {worst}");
        assert_eq!((e, assignment), (scalar.1, scalar.2.clone()), "{level:?}");
    }
}

#[test]
fn hausdorff_and_closest_distance_match_brute_force_on_both_search_paths() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let d = |p: &[f32; 3], q: &[f32; 3]| (0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum::<f64>().sqrt();
    let nearest = |p: &[f32; 3], b: &[[f32; 3]]| b.iter().map(|q| d(p, q)).fold(f64::INFINITY, f64::min);
    // 300 x 200 points search all pairs, 1000 x 900 a grid.
    for (na, nb) in [(300, 200), (1000, 900)] {
        let (a, mut b) = (cloud(&mut rng, na), cloud(&mut rng, nb));
        b.iter_mut().for_each(|p| p[2] += 0.03); // overlapping, offset clouds
        let directed = |a: &[[f32; 3]], b: &[[f32; 3]]| a.iter().map(|p| nearest(p, b)).fold(0.0, f64::max);
        let hausdorff = directed(&a, &b).max(directed(&b, &a));
        let closest = a.iter().map(|p| nearest(p, &b)).fold(f64::INFINITY, f64::min);
        assert!((dexwm_plan::hausdorff(&a, &b) - hausdorff).abs() < 1e-6, "{na} x {nb}");
        assert!((dexwm_plan::closest_distance(&a, &b) - closest).abs() < 1e-6, "{na} x {nb}");
    }
    assert_eq!(dexwm_plan::hausdorff(&[], &[[0.0; 3]]), 0.0);
    assert_eq!(dexwm_plan::closest_distance(&[[0.0; 3]], &[]), f64::INFINITY);
}
