//! Farthest-point sampling: pick `k` of `n` points, each the farthest from
//! those already picked. Used for hand particles, object particles and
//! perceived clouds.

/// Indices of `k` points chosen by farthest-point sampling, starting from
/// `start`. Deterministic; ties go to the lowest index. Returns all indices
/// (in FPS order) when `k >= points.len()`.
///
/// Cost is `O(n·k)` with a structure-of-arrays inner loop the compiler
/// vectorises; squared f32 distances keep it exact for the comparison.
pub fn farthest_point_sampling(points: &[[f32; 3]], k: usize, start: usize) -> Vec<usize> {
    let n = points.len();
    if n == 0 || k == 0 {
        return Vec::new();
    }
    let k = k.min(n);
    let (xs, ys, zs): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        points.iter().map(|p| p[0]).collect(),
        points.iter().map(|p| p[1]).collect(),
        points.iter().map(|p| p[2]).collect(),
    );
    let mut dist = vec![f32::INFINITY; n];
    let mut chosen = Vec::with_capacity(k);
    let mut current = start.min(n - 1);
    for _ in 0..k {
        chosen.push(current);
        let (cx, cy, cz) = (xs[current], ys[current], zs[current]);
        dist[current] = f32::NEG_INFINITY;
        // Update the distances, then find the farthest in a second pass: two
        // simple loops vectorise, one fused loop with an argmax does not.
        for i in 0..n {
            let (dx, dy, dz) = (xs[i] - cx, ys[i] - cy, zs[i] - cz);
            let d = dx * dx + dy * dy + dz * dz;
            dist[i] = dist[i].min(d);
        }
        let mut best = 0;
        let mut best_d = f32::NEG_INFINITY;
        for (i, &d) in dist.iter().enumerate() {
            if d > best_d {
                best_d = d;
                best = i;
            }
        }
        current = best;
    }
    chosen
}
