//! Exact linear assignment (minimum-cost perfect matching of a square cost
//! matrix) by shortest augmenting paths with dual potentials — the
//! Jonker–Volgenant family that scipy's `linear_sum_assignment` also uses.
//! Every step keeps the duals feasible and matched pairs tight, so the result
//! is optimal; a warm start reuses a previous solution's column potentials and
//! keeps every previous pair that is still tight. Cold starts reduce columns
//! and then rows (augmenting row reduction) before the shortest paths.

use crate::error::{PlanError, Result};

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
    let c = |i: usize, j: usize| cost[i * n + j];
    let mut v = vec![0.0f64; n];
    let mut col_to_row = vec![usize::MAX; n];
    let mut row_to_col = vec![usize::MAX; n];
    let mut u = vec![0.0f64; n];
    if let Some(w) = warm.filter(|w| w.row_to_col.len() == n && w.col_potential.len() == n) {
        seed_from_previous(cost, n, w, &mut u, &mut v, &mut row_to_col, &mut col_to_row);
    } else {
        // Column reduction (Jonker–Volgenant): v_j = min_i c_ij keeps every reduced cost
        // non-negative, and each column's cheapest row, if still free, takes it (tight).
        for j in (0..n).rev() {
            let (mut best, mut row) = (f64::INFINITY, 0);
            for i in 0..n {
                if c(i, j) < best {
                    best = c(i, j);
                    row = i;
                }
            }
            v[j] = best;
            if row_to_col[row] == usize::MAX {
                row_to_col[row] = j;
                col_to_row[j] = row;
            }
        }
        augmenting_row_reduction(cost, n, &mut u, &mut v, &mut row_to_col, &mut col_to_row);
    }
    // Shortest augmenting path from each free row (Dijkstra on reduced costs).
    let mut dist = vec![0.0f64; n];
    let mut pred = vec![0usize; n];
    let mut remaining: Vec<usize> = Vec::with_capacity(n);
    let mut scanned: Vec<usize> = Vec::with_capacity(n);
    for start in 0..n {
        if row_to_col[start] != usize::MAX {
            continue;
        }
        remaining.clear();
        remaining.extend(0..n);
        scanned.clear();
        let row = &cost[start * n..(start + 1) * n];
        for j in 0..n {
            dist[j] = row[j] - u[start] - v[j];
            pred[j] = start;
        }
        let sink;
        let mut min_dist;
        let mut i = start;
        let mut first = true;
        loop {
            if !first {
                // Extend the tree through row i (matched to the last scanned column, reduced cost 0).
                let row = &cost[i * n..(i + 1) * n];
                let base = min_dist_of(&scanned, &dist) - u[i];
                for &j in &remaining {
                    let d = base + row[j] - v[j];
                    if d < dist[j] {
                        dist[j] = d;
                        pred[j] = i;
                    }
                }
            }
            first = false;
            // The unscanned column nearest to the tree; among ties a free column ends the search.
            let mut k_best = usize::MAX;
            min_dist = f64::INFINITY;
            for (k, &j) in remaining.iter().enumerate() {
                let d = dist[j];
                if d < min_dist
                    || (d == min_dist
                        && col_to_row[j] == usize::MAX
                        && k_best != usize::MAX
                        && col_to_row[remaining[k_best]] != usize::MAX)
                {
                    min_dist = d;
                    k_best = k;
                }
            }
            if k_best == usize::MAX {
                return Err(PlanError::Input("assignment problem is infeasible".into()));
            }
            let j_best = remaining.swap_remove(k_best);
            scanned.push(j_best);
            i = col_to_row[j_best];
            if i == usize::MAX {
                sink = j_best;
                break;
            }
        }
        // Update the potentials so that the tree's edges become tight.
        for &j in &scanned {
            if j == sink {
                continue;
            }
            let i = col_to_row[j];
            v[j] += dist[j] - min_dist;
            u[i] -= dist[j] - min_dist;
        }
        u[start] += min_dist;
        // Augment along the path ending at `sink`.
        let mut j = sink;
        loop {
            let i = pred[j];
            col_to_row[j] = i;
            let prev = row_to_col[i];
            row_to_col[i] = j;
            if i == start {
                break;
            }
            j = prev;
        }
    }
    // Make the row potentials exact for the final duals (u_i = c(i, σ(i)) − v_σ(i)).
    let total = row_to_col.iter().enumerate().map(|(i, &j)| c(i, j)).sum();
    Ok(Assignment { row_to_col, cost: total, col_potential: v })
}

/// Jonker–Volgenant's augmenting row reduction (two passes): each free row
/// takes the column of its smallest reduced cost c − v, lowering that
/// column's potential to the row's second smallest, and the row it displaces
/// becomes free. Only potentials of columns decrease, so every c − v stays
/// non-negative; afterwards matched rows get u = c − v (tight) and free rows
/// u = 0, the invariants the shortest-path phase needs. Most rows end matched
/// here, cheaply.
fn augmenting_row_reduction(
    cost: &[f64],
    n: usize,
    u: &mut [f64],
    v: &mut [f64],
    row_to_col: &mut [usize],
    col_to_row: &mut [usize],
) {
    const NONE: usize = usize::MAX;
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
            let row = &cost[i * n..(i + 1) * n];
            let (mut u1, mut j1, mut u2, mut j2) = (f64::INFINITY, NONE, f64::INFINITY, NONE);
            for (j, (&c, &vj)) in row.iter().zip(v.iter()).enumerate() {
                let h = c - vj;
                if h < u2 {
                    if h >= u1 {
                        u2 = h;
                        j2 = j;
                    } else {
                        u2 = u1;
                        j2 = j1;
                        u1 = h;
                        j1 = j;
                    }
                }
            }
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
        u[i] = if j == NONE { 0.0 } else { cost[i * n + j] - v[j] };
    }
}

/// The tree distance of the column scanned last (the distance at which its row joined).
#[inline]
fn min_dist_of(scanned: &[usize], dist: &[f64]) -> f64 {
    scanned.last().map_or(0.0, |&j| dist[j])
}

/// Starts from a previous solution: its column potentials, row potentials that keep every
/// reduced cost non-negative, and every previous pair that is still tight.
fn seed_from_previous(
    cost: &[f64],
    n: usize,
    w: &Assignment,
    u: &mut [f64],
    v: &mut [f64],
    row_to_col: &mut [usize],
    col_to_row: &mut [usize],
) {
    let c = |i: usize, j: usize| cost[i * n + j];
    v.copy_from_slice(&w.col_potential);
    for (i, ui) in u.iter_mut().enumerate() {
        *ui = (0..n).map(|j| c(i, j) - v[j]).fold(f64::INFINITY, f64::min);
    }
    for (i, &j) in w.row_to_col.iter().enumerate() {
        if j >= n || col_to_row[j] != usize::MAX {
            continue;
        }
        if (c(i, j) - u[i] - v[j]).abs() <= 1e-12 * (1.0 + c(i, j).abs()) {
            row_to_col[i] = j;
            col_to_row[j] = i;
        }
    }
}
