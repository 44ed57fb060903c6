//! The planning cost J = CD + EMD between point clouds, as the paper's
//! authors compute it: Chamfer is the mean nearest Euclidean distance in both
//! directions, summed (not squared); EMD is the optimal one-to-one
//! assignment of equal-size clouds, as the mean matched Euclidean distance.

use crate::assignment::{Assignment, solve};
use crate::error::{PlanError, Result};
use rayon::prelude::*;

fn check(what: &str, a: &[[f32; 3]]) -> Result<()> {
    if a.is_empty() {
        return Err(PlanError::Input(format!("{what} is empty")));
    }
    if let Some(i) = a.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(PlanError::Input(format!("{what} point {i} is not finite: {:?}", a[i])));
    }
    Ok(())
}

#[inline]
fn dist(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// A uniform grid over points for nearest-neighbour queries.
struct Grid<'a> {
    points: &'a [[f32; 3]],
    lo: [f32; 3],
    cell: f32,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl<'a> Grid<'a> {
    fn new(points: &'a [[f32; 3]]) -> Self {
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in points {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max).max(1e-6);
        // About two points per cell.
        let per_axis = ((points.len() as f32 / 2.0).cbrt().ceil() as usize).max(1);
        let cell = extent / per_axis as f32 * 1.0001;
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell) as usize + 1).max(1));
        let index = |p: &[f32; 3]| {
            let c = [0, 1, 2].map(|k| (((p[k] - lo[k]) / cell) as usize).min(dims[k] - 1));
            (c[0] * dims[1] + c[1]) * dims[2] + c[2]
        };
        let cells = dims[0] * dims[1] * dims[2];
        let mut count = vec![0u32; cells + 1];
        for p in points {
            count[index(p) + 1] += 1;
        }
        for i in 0..cells {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; points.len()];
        for (i, p) in points.iter().enumerate() {
            let c = index(p);
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        Self { points, lo, cell, dims, start: count, items }
    }

    /// Distance from `q` to its nearest point, searching rings of cells outward.
    fn nearest(&self, q: &[f32; 3]) -> f32 {
        // Start from the cell of q's projection onto the grid: distances from q to
        // grid points are at least those from the projection, so the ring bound holds.
        let c = [0, 1, 2].map(|k| (((q[k] - self.lo[k]) / self.cell).floor() as i64).clamp(0, self.dims[k] as i64 - 1));
        let mut best = f32::INFINITY;
        let max_ring = *self.dims.iter().max().unwrap_or(&1) as i64 + 1;
        for ring in 0..=max_ring {
            // Every point in ring r is at least (r - 1) cells away.
            if best < (ring as f32 - 1.0) * self.cell {
                break;
            }
            for dx in -ring..=ring {
                for dy in -ring..=ring {
                    for dz in -ring..=ring {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != ring {
                            continue;
                        }
                        let (x, y, z) = (c[0] + dx, c[1] + dy, c[2] + dz);
                        if x < 0
                            || y < 0
                            || z < 0
                            || x >= self.dims[0] as i64
                            || y >= self.dims[1] as i64
                            || z >= self.dims[2] as i64
                        {
                            continue;
                        }
                        let cell = (x as usize * self.dims[1] + y as usize) * self.dims[2] + z as usize;
                        for &i in &self.items[self.start[cell] as usize..self.start[cell + 1] as usize] {
                            best = best.min(dist(q, &self.points[i as usize]));
                        }
                    }
                }
            }
        }
        best
    }
}

/// Pairs up to which all pairs beat the grid index (`cargo bench --bench cost`:
/// 300 x 300 all pairs 35 us, grid 65 us; 1000 x 1000 372 us against 333 us).
const ALL_PAIRS_LIMIT: usize = 800 * 800;

/// Lanes of the all-pairs kernel: plain arrays the compiler keeps in vector registers.
const LANES: usize = 8;

/// A cloud as structure-of-arrays padded to whole lanes; padding sits far
/// away so that it never wins a minimum.
struct Lanes {
    x: Vec<[f32; LANES]>,
    y: Vec<[f32; LANES]>,
    z: Vec<[f32; LANES]>,
}

impl Lanes {
    fn new(points: &[[f32; 3]]) -> Self {
        let chunks = points.len().div_ceil(LANES);
        let far = f32::MAX.sqrt() / 2.0;
        let (mut x, mut y, mut z) =
            (vec![[far; LANES]; chunks], vec![[0.0; LANES]; chunks], vec![[0.0; LANES]; chunks]);
        for (j, p) in points.iter().enumerate() {
            let (c, l) = (j / LANES, j % LANES);
            (x[c][l], y[c][l], z[c][l]) = (p[0], p[1], p[2]);
        }
        Self { x, y, z }
    }
}

/// Distance from `p` to its nearest point of `b`, by all pairs.
fn nearest_in_lanes(p: &[f32; 3], b: &Lanes) -> f32 {
    let mut best = [f32::INFINITY; LANES];
    for ((x, y), z) in b.x.iter().zip(&b.y).zip(&b.z) {
        for l in 0..LANES {
            let (dx, dy, dz) = (p[0] - x[l], p[1] - y[l], p[2] - z[l]);
            let d = dx * dx + dy * dy + dz * dz;
            best[l] = if d < best[l] { d } else { best[l] };
        }
    }
    best.iter().fold(f32::INFINITY, |m, &d| if d < m { d } else { m }).sqrt()
}

/// The distance from each point of `a` to its nearest point of `b`, folded
/// by `fold` from `init`: small clouds (the planner's hundreds of points) by
/// one pass over all pairs, large ones through a grid index.
fn fold_nearest(a: &[[f32; 3]], b: &[[f32; 3]], init: f64, fold: impl Fn(f64, f64) -> f64) -> f64 {
    if a.len() * b.len() <= ALL_PAIRS_LIMIT {
        let lanes = Lanes::new(b);
        a.iter().map(|p| nearest_in_lanes(p, &lanes) as f64).fold(init, fold)
    } else {
        let grid = Grid::new(b);
        a.iter().map(|p| grid.nearest(p) as f64).fold(init, fold)
    }
}

/// Chamfer distance: mean nearest distance from `a` to `b` plus from `b` to `a`.
pub fn chamfer(a: &[[f32; 3]], b: &[[f32; 3]]) -> Result<f32> {
    check("first cloud", a)?;
    check("second cloud", b)?;
    let mean = |a: &[[f32; 3]], b: &[[f32; 3]]| fold_nearest(a, b, 0.0, |s, d| s + d) / a.len() as f64;
    Ok((mean(a, b) + mean(b, a)) as f32)
}

/// The symmetric Hausdorff distance (m): the largest distance from a point of
/// either cloud to the other, e.g. how far the clay moved between two
/// observations whose particles do not correspond. 0 where a cloud is empty.
pub fn hausdorff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return 0.0;
    }
    fold_nearest(a, b, 0.0, f64::max).max(fold_nearest(b, a, 0.0, f64::max))
}

/// The smallest distance between a point of `a` and a point of `b` (m;
/// infinite where a cloud is empty), e.g. how close a hand came to the clay.
pub fn closest_distance(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    if b.is_empty() {
        return f64::INFINITY;
    }
    fold_nearest(a, b, f64::INFINITY, f64::min)
}

/// The Euclidean cost matrix, row-major `a.len() × b.len()`, in f64 (each
/// entry is the distance of the f32 points, widened).
pub fn cost_matrix(a: &[[f32; 3]], b: &[[f32; 3]], out: &mut Vec<f64>) {
    dexwm_graph::simd::dispatch(CostMatrix { a, b, out });
}

/// [`cost_matrix`] compiled for the CPU's widest vectors: `b` as
/// structure-of-arrays so that a row is one vectorised loop.
struct CostMatrix<'a> {
    a: &'a [[f32; 3]],
    b: &'a [[f32; 3]],
    out: &'a mut Vec<f64>,
}

impl pulp::WithSimd for CostMatrix<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let m = self.b.len();
        let [bx, by, bz] = [0, 1, 2].map(|k| self.b.iter().map(|q| q[k]).collect::<Vec<f32>>());
        self.out.clear();
        self.out.resize(self.a.len() * m, 0.0);
        for (p, row) in self.a.iter().zip(self.out.chunks_exact_mut(m.max(1))) {
            for (((o, &x), &y), &z) in row.iter_mut().zip(&bx).zip(&by).zip(&bz) {
                *o = ((p[0] - x).powi(2) + (p[1] - y).powi(2) + (p[2] - z).powi(2)).sqrt() as f64;
            }
        }
    }
}

/// Exact EMD of equal-size clouds and the optimal assignment (`a[i]` ↔ `b[assignment[i]]`).
/// `warm` is a previous solution (e.g. of the last MPC iteration) to start from.
pub fn emd(a: &[[f32; 3]], b: &[[f32; 3]], warm: Option<&Assignment>) -> Result<(f32, Assignment)> {
    check("first cloud", a)?;
    check("second cloud", b)?;
    if a.len() != b.len() {
        return Err(PlanError::Input(format!("EMD needs clouds of equal size, got {} and {}", a.len(), b.len())));
    }
    let mut cost = Vec::new();
    cost_matrix(a, b, &mut cost);
    let sol = solve(&cost, a.len(), warm)?;
    Ok(((sol.cost / a.len() as f64) as f32, sol))
}

/// CD + EMD of many predicted clouds against one target, in parallel.
pub fn cd_emd_batch(predictions: &[Vec<[f32; 3]>], target: &[[f32; 3]]) -> Result<Vec<f32>> {
    predictions.par_iter().map(|p| Ok(chamfer(p, target)? + emd(p, target, None)?.0)).collect()
}
