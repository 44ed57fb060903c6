//! Exact linear assignment (minimum-cost perfect matching of a square cost
//! matrix) by shortest augmenting paths with dual potentials — the
//! Jonker–Volgenant family that scipy's `linear_sum_assignment` also uses.
//! Every step keeps the duals feasible and matched pairs tight, so the result
//! is optimal; a warm start reuses a previous solution's column potentials and
//! keeps every previous pair that is still tight. Cold starts reduce columns
//! and then rows (augmenting row reduction) before the shortest paths.
//!
//! The scans over a row (reduced costs, the tree's distance labels, their
//! minimum) run on whole SIMD vectors, compiled for the best instruction set
//! the CPU has (pulp's run-time dispatch). Among equal values the smallest
//! column wins, whatever the vector width, so the assignment is the same on
//! every machine.

use crate::error::{PlanError, Result};
use pulp::Simd;

const NONE: usize = usize::MAX;

/// An optimal assignment with the duals that certify it.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// `row_to_col[i]` is the column matched to row `i`.
    pub row_to_col: Vec<usize>,
    /// Total cost of the matching.
    pub cost: f64,
    /// Column potentials (the dual solution), reused by warm starts.
    pub col_potential: Vec<f64>,
}

/// Solves the `n × n` assignment problem for `cost` (row-major, finite).
pub fn solve(cost: &[f64], n: usize, warm: Option<&Assignment>) -> Result<Assignment> {
    if cost.len() != n * n {
        return Err(PlanError::Input(format!("cost matrix has {} entries, expected {n} × {n}", cost.len())));
    }
    if let Some(i) = cost.iter().position(|c| !c.is_finite()) {
        return Err(PlanError::Input(format!("cost[{}][{}] is not finite", i / n, i % n)));
    }
    dexwm_graph::simd::dispatch(Solve { cost, n, warm })
}

struct Solve<'a> {
    cost: &'a [f64],
    n: usize,
    warm: Option<&'a Assignment>,
}

impl pulp::WithSimd for Solve<'_> {
    type Output = Result<Assignment>;
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Self::Output {
        solve_in(simd, self.cost, self.n, self.warm)
    }
}

/// The problem: the row-major `n × n` cost matrix and the column indices
/// (as vector lanes, for the argmin kernels).
struct Problem<'a> {
    cost: &'a [f64],
    n: usize,
    cols: Vec<u64>,
}

impl Problem<'_> {
    /// Row `i` of the cost matrix.
    #[inline(always)]
    fn row(&self, i: usize) -> &[f64] {
        &self.cost[i * self.n..(i + 1) * self.n]
    }
}

/// A partial matching and the dual potentials (`u` of rows, `v` of columns)
/// that keep every reduced cost c − u − v non-negative and matched pairs tight.
struct State {
    u: Vec<f64>,
    v: Vec<f64>,
    row_to_col: Vec<usize>,
    col_to_row: Vec<usize>,
}

impl State {
    fn empty(n: usize) -> Self {
        Self { u: vec![0.0; n], v: vec![0.0; n], row_to_col: vec![NONE; n], col_to_row: vec![NONE; n] }
    }

    fn matched(&mut self, i: usize, j: usize) {
        self.row_to_col[i] = j;
        self.col_to_row[j] = i;
    }
}

#[inline(always)]
fn solve_in<S: Simd>(simd: S, cost: &[f64], n: usize, warm: Option<&Assignment>) -> Result<Assignment> {
    let p = Problem { cost, n, cols: (0..n as u64).collect() };
    let mut st = State::empty(n);
    if let Some(w) = warm.filter(|w| w.row_to_col.len() == n && w.col_potential.len() == n) {
        seed_from_previous(simd, &p, w, &mut st);
    } else {
        column_reduction(&p, &mut st);
        augmenting_row_reduction(simd, &p, &mut st);
    }
    shortest_augmenting_paths(simd, &p, &mut st)?;
    let total = st.row_to_col.iter().enumerate().map(|(i, &j)| cost[i * n + j]).sum();
    Ok(Assignment { row_to_col: st.row_to_col, cost: total, col_potential: st.v })
}

/// Jonker–Volgenant's column reduction: v_j = min_i c_ij keeps every reduced
/// cost non-negative, and each column's cheapest row (the first among equals),
/// if still free, takes it (tight).
#[inline(always)]
fn column_reduction(p: &Problem<'_>, st: &mut State) {
    let mut cheapest = vec![0u64; p.n];
    st.v.fill(f64::INFINITY);
    for i in 0..p.n {
        for ((vj, rj), &c) in st.v.iter_mut().zip(cheapest.iter_mut()).zip(p.row(i)) {
            let better = c < *vj;
            *vj = if better { c } else { *vj };
            *rj = if better { i as u64 } else { *rj };
        }
    }
    for j in (0..p.n).rev() {
        let i = cheapest[j] as usize;
        if st.row_to_col[i] == NONE {
            st.matched(i, j);
        }
    }
}

/// Jonker–Volgenant's augmenting row reduction (two passes): each free row
/// takes the column of its smallest reduced cost c − v, lowering that
/// column's potential to the row's second smallest, and the row it displaces
/// becomes free. Only potentials of columns decrease, so every c − v stays
/// non-negative; afterwards matched rows get u = c − v (tight) and free rows
/// u = 0, the invariants the shortest-path phase needs. Most rows end matched
/// here, cheaply.
#[inline(always)]
fn augmenting_row_reduction<S: Simd>(simd: S, p: &Problem<'_>, st: &mut State) {
    let n = p.n;
    let State { u, v, row_to_col, col_to_row } = st;
    let mut free: Vec<usize> = (0..n).filter(|&i| row_to_col[i] == NONE).collect();
    for _ in 0..2 {
        let mut next_free = Vec::with_capacity(free.len());
        let mut k = 0;
        // Bound the work: a row is re-queued at most a few times per pass.
        let mut budget = 4 * n + free.len();
        while k < free.len() && budget > 0 {
            budget -= 1;
            let i = free[k];
            k += 1;
            let (u1, mut j1, u2, j2) = two_smallest(simd, p.row(i), v, &p.cols);
            if j1 == NONE {
                continue;
            }
            let mut i0 = col_to_row[j1];
            let strict = u1 < u2;
            if strict {
                v[j1] -= u2 - u1;
            } else if i0 != NONE && j2 != NONE {
                // A tie: take the second column instead of displacing the first's row.
                j1 = j2;
                i0 = col_to_row[j1];
            }
            if i0 != NONE {
                row_to_col[i0] = NONE;
                if strict {
                    // Process the displaced row right away.
                    k -= 1;
                    free[k] = i0;
                } else {
                    next_free.push(i0);
                }
            }
            row_to_col[i] = j1;
            col_to_row[j1] = i;
        }
        next_free.extend_from_slice(&free[k.min(free.len())..]);
        free = next_free;
    }
    for i in 0..n {
        let j = row_to_col[i];
        u[i] = if j == NONE { 0.0 } else { p.row(i)[j] - v[j] };
    }
}

/// Starts from a previous solution: its column potentials, row potentials that keep every
/// reduced cost non-negative, and every previous pair that is still tight.
#[inline(always)]
fn seed_from_previous<S: Simd>(simd: S, p: &Problem<'_>, w: &Assignment, st: &mut State) {
    st.v.copy_from_slice(&w.col_potential);
    for i in 0..p.n {
        st.u[i] = smallest_reduced(simd, p.row(i), &st.v);
    }
    for (i, &j) in w.row_to_col.iter().enumerate() {
        if j >= p.n || st.col_to_row[j] != NONE {
            continue;
        }
        let c = p.row(i)[j];
        if (c - st.u[i] - st.v[j]).abs() <= 1e-12 * (1.0 + c.abs()) {
            st.matched(i, j);
        }
    }
}

/// Dijkstra on reduced costs from each free row to the nearest free column,
/// then dual update (the tree's edges become tight) and augmentation.
#[inline(always)]
fn shortest_augmenting_paths<S: Simd>(simd: S, p: &Problem<'_>, st: &mut State) -> Result<()> {
    let (n, cols) = (p.n, &p.cols);
    let State { u, v, row_to_col, col_to_row } = st;
    // `label[j]`: tentative tree distance of an unscanned column; NaN once scanned
    // (NaN neither improves nor wins a comparison). `dist[j]`: final distance of a
    // scanned column. `pred[j]`: the row through which column j was reached.
    let mut label = vec![0.0f64; n];
    let mut dist = vec![0.0f64; n];
    let mut pred = vec![0u64; n];
    let mut scanned: Vec<usize> = Vec::with_capacity(n);
    for start in 0..n {
        if row_to_col[start] != NONE {
            continue;
        }
        scanned.clear();
        // The tree is the start row alone: every label is its reduced cost (relaxing from ∞).
        label.fill(f64::INFINITY);
        let (mut min_dist, mut j) =
            relax_and_argmin(simd, &mut label, &mut pred, (p.row(start), -u[start], start as u64), v, cols);
        let sink = loop {
            if j == NONE || min_dist.is_infinite() {
                return Err(PlanError::Input("assignment problem is infeasible".into()));
            }
            dist[j] = min_dist;
            label[j] = f64::NAN;
            scanned.push(j);
            let i = col_to_row[j];
            if i == NONE {
                break j;
            }
            // Extend the tree through row i (matched to column j, reduced cost 0).
            let through = (p.row(i), min_dist - u[i], i as u64);
            (min_dist, j) = relax_and_argmin(simd, &mut label, &mut pred, through, v, cols);
        };
        // Update the potentials so that the tree's edges become tight (`min_dist` is the sink's).
        for &j in &scanned {
            if j != sink {
                v[j] += dist[j] - min_dist;
                u[col_to_row[j]] -= dist[j] - min_dist;
            }
        }
        u[start] += min_dist;
        // Augment along the path ending at `sink`.
        let mut j = sink;
        loop {
            let i = pred[j] as usize;
            col_to_row[j] = i;
            let prev = row_to_col[i];
            row_to_col[i] = j;
            if i == start {
                break;
            }
            j = prev;
        }
    }
    Ok(())
}

// ---- Kernels over one row, on whole vectors, two accumulators to hide the
// ---- compare-and-select latency.

/// `(value, column)` pairs in order: smaller value, then smaller column.
#[inline(always)]
fn before(a: (f64, u64), b: (f64, u64)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

/// The lanes of a vector.
#[inline(always)]
fn lanes<T: pulp::bytemuck::Pod, V: pulp::bytemuck::Pod>(v: &V) -> &[T] {
    pulp::bytemuck::cast_slice(core::slice::from_ref(v))
}

/// With `through = (row, base, i)`, relaxes the labels through row `i`
/// entered at distance `base`: `label[j] = min(label[j], base + row[j] - v[j])`,
/// `pred[j] = i` where that improves. Returns the smallest label and its
/// column (the first among equals; scanned columns are NaN and never win).
#[inline(always)]
fn relax_and_argmin<S: Simd>(
    simd: S,
    label: &mut [f64],
    pred: &mut [u64],
    (row, base, i): (&[f64], f64, u64),
    v: &[f64],
    cols: &[u64],
) -> (f64, usize) {
    let (l_head, l_tail) = S::as_mut_simd_f64s(label);
    let (p_head, p_tail) = S::as_mut_simd_u64s(pred);
    let (r_head, r_tail) = S::as_simd_f64s(row);
    let (v_head, v_tail) = S::as_simd_f64s(v);
    let (c_head, c_tail) = S::as_simd_u64s(cols);
    let inf = simd.splat_f64s(f64::INFINITY);
    let (base_s, i_s) = (simd.splat_f64s(base), simd.splat_u64s(i));
    let step = |l: &mut S::f64s, p: &mut S::u64s, r: S::f64s, vj: S::f64s, c: S::u64s, acc: &mut (S::f64s, S::u64s)| {
        let d = simd.sub_f64s(simd.add_f64s(base_s, r), vj);
        let better = simd.less_than_f64s(d, *l);
        *l = simd.select_f64s(better, d, *l);
        *p = simd.select_u64s(better, i_s, *p);
        let wins = simd.less_than_f64s(*l, acc.0);
        acc.0 = simd.select_f64s(wins, *l, acc.0);
        acc.1 = simd.select_u64s(wins, c, acc.1);
    };
    let mut acc = [(inf, simd.splat_u64s(u64::MAX)); 2];
    let [a0, a1] = &mut acc;
    let pairs = l_head.len() / 2 * 2;
    let (l_pairs, l_last) = l_head.split_at_mut(pairs);
    let (p_pairs, p_last) = p_head.split_at_mut(pairs);
    for ((((l, p), r), vj), c) in l_pairs
        .chunks_exact_mut(2)
        .zip(p_pairs.chunks_exact_mut(2))
        .zip(r_head.chunks_exact(2))
        .zip(v_head.chunks_exact(2))
        .zip(c_head.chunks_exact(2))
    {
        let ([l0, l1], [p0, p1]) = (l, p) else { unreachable!("chunks of two") };
        step(l0, p0, r[0], vj[0], c[0], a0);
        step(l1, p1, r[1], vj[1], c[1], a1);
    }
    for ((l, p), k) in l_last.iter_mut().zip(p_last.iter_mut()).zip(pairs..) {
        step(l, p, r_head[k], v_head[k], c_head[k], a0);
    }
    let mut best = (f64::INFINITY, u64::MAX);
    for (value, col) in acc {
        for (&x, &c) in lanes::<f64, _>(&value).iter().zip(lanes::<u64, _>(&col)) {
            if before((x, c), best) {
                best = (x, c);
            }
        }
    }
    for ((((l, p), &r), &vj), &c) in l_tail.iter_mut().zip(p_tail.iter_mut()).zip(r_tail).zip(v_tail).zip(c_tail) {
        let d = base + r - vj;
        if d < *l {
            *l = d;
            *p = i;
        }
        if before((*l, c), best) {
            best = (*l, c);
        }
    }
    (best.0, if best.1 == u64::MAX { NONE } else { best.1 as usize })
}

/// The two smallest reduced costs `row[j] - v[j]` and their columns, in the
/// order of [`before`]; a column is `NONE` where the row has fewer.
#[inline(always)]
fn two_smallest<S: Simd>(simd: S, row: &[f64], v: &[f64], cols: &[u64]) -> (f64, usize, f64, usize) {
    let (r_head, r_tail) = S::as_simd_f64s(row);
    let (v_head, v_tail) = S::as_simd_f64s(v);
    let (c_head, c_tail) = S::as_simd_u64s(cols);
    let (inf, none) = (simd.splat_f64s(f64::INFINITY), simd.splat_u64s(u64::MAX));
    // Per lane: smallest (u1, j1) and second smallest (u2, j2).
    type Lanes<S> = (<S as Simd>::f64s, <S as Simd>::u64s, <S as Simd>::f64s, <S as Simd>::u64s);
    let step = |(u1, j1, u2, j2): &mut Lanes<S>, r: S::f64s, vj: S::f64s, c: S::u64s| {
        let h = simd.sub_f64s(r, vj);
        let lt1 = simd.less_than_f64s(h, *u1);
        let lt2 = simd.less_than_f64s(h, *u2);
        *u2 = simd.select_f64s(lt1, *u1, simd.select_f64s(lt2, h, *u2));
        *j2 = simd.select_u64s(lt1, *j1, simd.select_u64s(lt2, c, *j2));
        *u1 = simd.select_f64s(lt1, h, *u1);
        *j1 = simd.select_u64s(lt1, c, *j1);
    };
    let mut acc = [(inf, none, inf, none); 2];
    let [a0, a1] = &mut acc;
    let pairs = r_head.len() / 2 * 2;
    for ((r, vj), c) in r_head[..pairs].chunks_exact(2).zip(v_head.chunks_exact(2)).zip(c_head.chunks_exact(2)) {
        step(a0, r[0], vj[0], c[0]);
        step(a1, r[1], vj[1], c[1]);
    }
    for k in pairs..r_head.len() {
        step(a0, r_head[k], v_head[k], c_head[k]);
    }
    let mut best = [(f64::INFINITY, u64::MAX); 2];
    let mut offer = |x: f64, c: u64| {
        if before((x, c), best[0]) {
            best = [(x, c), best[0]];
        } else if before((x, c), best[1]) {
            best[1] = (x, c);
        }
    };
    for (u1, j1, u2, j2) in acc {
        for (values, cols) in [(u1, j1), (u2, j2)] {
            for (&x, &c) in lanes::<f64, _>(&values).iter().zip(lanes::<u64, _>(&cols)) {
                offer(x, c);
            }
        }
    }
    for ((&r, &vj), &c) in r_tail.iter().zip(v_tail).zip(c_tail) {
        offer(r - vj, c);
    }
    let col = |c: u64| if c == u64::MAX { NONE } else { c as usize };
    (best[0].0, col(best[0].1), best[1].0, col(best[1].1))
}

/// `min_j row[j] - v[j]`.
#[inline(always)]
fn smallest_reduced<S: Simd>(simd: S, row: &[f64], v: &[f64]) -> f64 {
    let (r_head, r_tail) = S::as_simd_f64s(row);
    let (v_head, v_tail) = S::as_simd_f64s(v);
    let mut acc = simd.splat_f64s(f64::INFINITY);
    for (&r, &vj) in r_head.iter().zip(v_head) {
        acc = simd.min_f64s(acc, simd.sub_f64s(r, vj));
    }
    let lane_min = lanes::<f64, _>(&acc).iter().fold(f64::INFINITY, |m, &x| m.min(x));
    r_tail.iter().zip(v_tail).fold(lane_min, |m, (&r, &vj)| m.min(r - vj))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorised solver gives the same assignment as its one-lane
    /// compilation, ties included (a lattice has many equal distances).
    #[test]
    fn every_vector_width_gives_the_same_assignment() {
        let n = 27;
        let points: Vec<[f64; 3]> = (0..n).map(|k| [(k % 3) as f64, ((k / 3) % 3) as f64, (k / 9) as f64]).collect();
        let shifted: Vec<[f64; 3]> = points.iter().map(|p| [p[0] + 0.5, p[1], p[2] + 1.0]).collect();
        let cost: Vec<f64> = points
            .iter()
            .flat_map(|p| {
                shifted
                    .iter()
                    .map(move |q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
            })
            .collect();
        use dexwm_graph::simd::{Level, with_level};
        let scalar = solve_in(pulp::Scalar::new(), &cost, n, None).expect("finite costs");
        let warm_scalar = solve_in(pulp::Scalar::new(), &cost, n, Some(&scalar)).expect("finite costs");
        // Every level the host supports, and the widest through the default dispatch.
        for level in Level::supported() {
            let at = |warm| with_level(level, || solve(&cost, n, warm).expect("finite costs"));
            assert_eq!(at(None), scalar, "{level:?}");
            assert_eq!(at(Some(&scalar)), warm_scalar, "{level:?}");
        }
        assert_eq!(solve(&cost, n, None).expect("finite costs"), scalar);
    }
}
