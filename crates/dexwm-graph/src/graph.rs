//! Radius graphs over particles: within each group at the inner radius,
//! between object and hand at the outer radius in both directions, no
//! self-loops. Scenes of a model's size (hundreds of particles, most of them
//! within a few radii of each other) test all pairs on whole SIMD vectors;
//! larger ones go through a uniform cell grid. Both give the same edges in the
//! same order. The Python training code builds its graphs with this same
//! function (through dexwm_py), so both sides agree.

/// Directed edges `source → target` with the radius that built each edge.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Edges {
    /// Source particle of each edge (PyG's `edge_index[0]`).
    pub source: Vec<u32>,
    /// Target particle of each edge, where its message is summed (`edge_index[1]`).
    pub target: Vec<u32>,
    /// The radius of each edge's graph (inner or outer).
    pub radius: Vec<f32>,
}

impl Edges {
    /// Number of edges.
    pub fn len(&self) -> usize {
        self.source.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.source.is_empty()
    }
}

/// Reusable buffers of the cell grid.
#[derive(Debug, Clone, Default)]
pub struct GraphScratch {
    order: Vec<u32>,
    keys: Vec<u64>,
    sorted_keys: Vec<u64>,
    candidates: Vec<(f32, u32, f32)>,
    incoming: Vec<(u32, u32, f32)>,
    source_start: Vec<usize>,
    /// Structure-of-arrays positions and groups for the all-pairs test.
    lanes: [Vec<f32>; 4],
}

/// Particles up to which all pairs are tested (`cargo bench --bench model`,
/// `radius_graph`: 500 particles of a reshaping scene, all pairs 0.05 ms, cells 0.8 ms).
/// A neighbour cap needs the grid's per-target candidate lists.
const ALL_PAIRS_LIMIT: usize = 2048;

/// The all-pairs radius graph: for each source, its distance to every
/// particle on whole vectors, then the edges of the lanes within radius, in
/// (source, target) order. Distances are computed as the grid computes them,
/// so both find the same edges.
struct AllPairs<'a> {
    positions: &'a [[f32; 3]],
    lanes: &'a [Vec<f32>; 4],
    radius_inner: f32,
    radius_outer: f32,
    out: &'a mut Edges,
}

impl pulp::WithSimd for AllPairs<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let Self { positions, lanes: [x, y, z, group], radius_inner, radius_outer, out } = self;
        let (ri2, ro2) = (radius_inner * radius_inner, radius_outer * radius_outer);
        let ((xh, xt), (yh, yt), (zh, zt), (gh, gt)) =
            (S::as_simd_f32s(x), S::as_simd_f32s(y), S::as_simd_f32s(z), S::as_simd_f32s(group));
        let lanes = S::F32_LANES;
        // Lane l of a vector within radius sets bit l: the edges of a vector are its set bits.
        // (At most 16 f32 lanes: AVX-512.)
        let bit: [u32; 16] = core::array::from_fn(|l| 1 << l);
        let (bits, _) = S::as_simd_u32s(&bit[..lanes.min(16)]);
        let (bits, zero) = (bits[0], simd.splat_u32s(0));
        let mut push = |s: usize, t: usize| {
            if s != t {
                let r = if group[s] == group[t] { radius_inner } else { radius_outer };
                out.source.push(s as u32);
                out.target.push(t as u32);
                out.radius.push(r);
            }
        };
        for (s, a) in positions.iter().enumerate() {
            let (ax, ay, az, ag) = (simd.splat_f32s(a[0]), simd.splat_f32s(a[1]), simd.splat_f32s(a[2]), group[s]);
            let (inner, outer, g) = (simd.splat_f32s(ri2), simd.splat_f32s(ro2), simd.splat_f32s(ag));
            for (c, (((&bx, &by), &bz), &bg)) in xh.iter().zip(yh).zip(zh).zip(gh).enumerate() {
                let (dx, dy, dz) = (simd.sub_f32s(ax, bx), simd.sub_f32s(ay, by), simd.sub_f32s(az, bz));
                let d2 =
                    simd.add_f32s(simd.add_f32s(simd.mul_f32s(dx, dx), simd.mul_f32s(dy, dy)), simd.mul_f32s(dz, dz));
                let r2 = simd.select_f32s(simd.equal_f32s(bg, g), inner, outer);
                let within = simd.select_u32s(simd.less_than_f32s(d2, r2), bits, zero);
                let flags: &[u32] = pulp::bytemuck::cast_slice(core::slice::from_ref(&within));
                let mut mask = flags.iter().fold(0u32, |m, &f| m | f);
                while mask != 0 {
                    push(s, c * lanes + mask.trailing_zeros() as usize);
                    mask &= mask - 1;
                }
            }
            let base = xh.len() * lanes;
            for (k, (((&bx, &by), &bz), &bg)) in xt.iter().zip(yt).zip(zt).zip(gt).enumerate() {
                let d2 = (a[0] - bx).powi(2) + (a[1] - by).powi(2) + (a[2] - bz).powi(2);
                if d2 < if bg == ag { ri2 } else { ro2 } {
                    push(s, base + k);
                }
            }
        }
    }
}

fn cell_key(c: [i32; 3]) -> u64 {
    // 21 bits per axis, offset to non-negative.
    let f = |v: i32| ((v + (1 << 20)) as u64) & 0x1f_ffff;
    (f(c[0]) << 42) | (f(c[1]) << 21) | f(c[2])
}

/// Builds the edges of `positions` where `is_hand[i]` tells the group of
/// particle `i`. Edges are sorted by (source, target). With `max_neighbors`,
/// each target keeps only its nearest incoming edges from its own group
/// (object–object, hand–hand: the authors' `k_neighbors_inner`); edges between
/// the object and the hand are all kept, as they carry the action, so the
/// object's edges never depend on where the hand is.
pub fn radius_graph(
    positions: &[[f32; 3]],
    is_hand: &[bool],
    radius_inner: f32,
    radius_outer: f32,
    max_neighbors: Option<usize>,
    scratch: &mut GraphScratch,
    out: &mut Edges,
) {
    out.source.clear();
    out.target.clear();
    out.radius.clear();
    let n = positions.len();
    let cell = radius_inner.max(radius_outer);
    if n == 0 || cell.is_nan() || cell <= 0.0 {
        return;
    }
    if n <= ALL_PAIRS_LIMIT && max_neighbors.is_none() {
        all_pairs(positions, is_hand, radius_inner, radius_outer, scratch, out);
    } else {
        grid(positions, is_hand, [radius_inner, radius_outer], max_neighbors, scratch, out);
    }
}

/// [`radius_graph`] by testing all pairs (no neighbour cap).
fn all_pairs(
    positions: &[[f32; 3]],
    is_hand: &[bool],
    radius_inner: f32,
    radius_outer: f32,
    scratch: &mut GraphScratch,
    out: &mut Edges,
) {
    let [x, y, z, group] = &mut scratch.lanes;
    for (v, k) in [(&mut *x, 0), (&mut *y, 1), (&mut *z, 2)] {
        v.clear();
        v.extend(positions.iter().map(|p| p[k]));
    }
    group.clear();
    group.extend(is_hand.iter().map(|&h| if h { 1.0 } else { 0.0 }));
    crate::simd::dispatch(AllPairs { positions, lanes: &scratch.lanes, radius_inner, radius_outer, out });
}

/// [`radius_graph`] through a cell grid with cells of the larger radius.
fn grid(
    positions: &[[f32; 3]],
    is_hand: &[bool],
    [radius_inner, radius_outer]: [f32; 2],
    max_neighbors: Option<usize>,
    scratch: &mut GraphScratch,
    out: &mut Edges,
) {
    let n = positions.len();
    let cell = radius_inner.max(radius_outer);
    let coord =
        |p: &[f32; 3]| [(p[0] / cell).floor() as i32, (p[1] / cell).floor() as i32, (p[2] / cell).floor() as i32];
    scratch.keys.clear();
    scratch.keys.extend(positions.iter().map(|p| cell_key(coord(p))));
    scratch.order.clear();
    scratch.order.extend(0..n as u32);
    let GraphScratch { order, keys, sorted_keys, candidates, incoming, source_start, .. } = scratch;
    order.sort_unstable_by_key(|&i| (keys[i as usize], i));
    sorted_keys.clear();
    sorted_keys.extend(order.iter().map(|&i| keys[i as usize]));
    incoming.clear();
    let (ri2, ro2) = (radius_inner * radius_inner, radius_outer * radius_outer);
    // For each target, gather sources from the 27 neighbouring cells.
    for t in 0..n {
        let c = coord(&positions[t]);
        candidates.clear();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let key = cell_key([c[0] + dx, c[1] + dy, c[2] + dz]);
                    let start = sorted_keys.partition_point(|&k| k < key);
                    for &s in order[start..].iter().take_while(|&&s| keys[s as usize] == key) {
                        let s_us = s as usize;
                        if s_us == t {
                            continue;
                        }
                        let (a, b) = (&positions[s_us], &positions[t]);
                        let d2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
                        if is_hand[s_us] != is_hand[t] {
                            // Object–hand edges carry the action: never capped.
                            if d2 < ro2 {
                                incoming.push((s, t as u32, radius_outer));
                            }
                        } else if d2 < ri2 {
                            candidates.push((d2, s, radius_inner));
                        }
                    }
                }
            }
        }
        if let Some(k) = max_neighbors
            && candidates.len() > k
        {
            candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            candidates.truncate(k);
        }
        for &(_, s, r) in candidates.iter() {
            incoming.push((s, t as u32, r));
        }
    }
    // `incoming` is in target order; a stable counting sort by source makes it (source, target).
    let e = incoming.len();
    out.source.resize(e, 0);
    out.target.resize(e, 0);
    out.radius.resize(e, 0.0);
    write_sorted_by(incoming, |&(s, _, _)| s, n, source_start, out, 0);
}

/// Reorders the edges `range` of `edges` stably by target (a counting sort
/// over `nodes` particles), so that each target's incoming edges are one run:
/// the order [`crate::nn::scatter_relu_messages`] sums fastest in. Edges
/// outside `range` stay where they are.
pub fn group_by_target(edges: &mut Edges, range: std::ops::Range<usize>, nodes: usize, scratch: &mut GraphScratch) {
    let GraphScratch { incoming, source_start: start, .. } = scratch;
    let (lo, hi) = (range.start, range.end.min(edges.len()));
    if hi <= lo + 1 {
        return;
    }
    incoming.clear();
    incoming.extend((lo..hi).map(|k| (edges.source[k], edges.target[k], edges.radius[k])));
    write_sorted_by(incoming, |&(_, t, _)| t, nodes, start, edges, lo);
}

/// Writes `items` (source, target, radius) into `out` from index `offset`, stably
/// sorted by `key`, a particle index below `nodes`: a counting sort, `start` its
/// buffer of bucket starts.
fn write_sorted_by(
    items: &[(u32, u32, f32)],
    key: impl Fn(&(u32, u32, f32)) -> u32,
    nodes: usize,
    start: &mut Vec<usize>,
    out: &mut Edges,
    offset: usize,
) {
    start.clear();
    start.resize(nodes + 1, 0);
    for item in items {
        start[key(item) as usize + 1] += 1;
    }
    for i in 0..nodes {
        start[i + 1] += start[i];
    }
    for item @ &(s, t, r) in items {
        let bucket = &mut start[key(item) as usize];
        let k = offset + *bucket;
        *bucket += 1;
        (out.source[k], out.target[k], out.radius[k]) = (s, t, r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Grouping by target keeps every edge, puts each target's edges in one run
    /// in their old relative order, and leaves the edges outside the range alone.
    #[test]
    fn grouping_by_target_is_a_stable_permutation_of_the_range() {
        let positions: Vec<[f32; 3]> = (0..40).map(|i| [(i % 7) as f32 * 0.01, (i / 7) as f32 * 0.01, 0.0]).collect();
        let is_hand: Vec<bool> = (0..40).map(|i| i >= 30).collect();
        let mut edges = Edges::default();
        let mut scratch = GraphScratch::default();
        radius_graph(&positions, &is_hand, 0.025, 0.03, None, &mut scratch, &mut edges);
        let before = edges.clone();
        let split = edges.len() / 3;
        group_by_target(&mut edges, split..before.len(), positions.len(), &mut scratch);
        let triple = |e: &Edges, k: usize| (e.source[k], e.target[k], e.radius[k].to_bits());
        assert!((0..split).all(|k| triple(&edges, k) == triple(&before, k)));
        let mut expected: Vec<_> = (split..before.len()).map(|k| triple(&before, k)).collect();
        expected.sort_by_key(|&(_, t, _)| t); // stable: ties keep their order
        let got: Vec<_> = (split..edges.len()).map(|k| triple(&edges, k)).collect();
        assert_eq!(got, expected);
        assert!(got.windows(2).any(|w| w[0].1 == w[1].1), "a scene with runs to group");
    }

    /// The all-pairs path and the grid find the same edges in the same order,
    /// on clustered scenes with duplicates and points exactly a radius apart.
    #[test]
    fn all_pairs_and_grid_agree() {
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        for (n, spread) in [(1, 0.05), (37, 0.05), (500, 0.06), (700, 0.3)] {
            let mut positions: Vec<[f32; 3]> =
                (0..n).map(|_| [next() * spread, next() * spread, next() * 0.04]).collect();
            if n > 2 {
                positions[1] = positions[0];
                positions[2] = [positions[0][0] + 0.025, positions[0][1], positions[0][2]];
            }
            let is_hand: Vec<bool> = (0..n).map(|i| i % 3 == 0).collect();
            let (mut a, mut b) = (Edges::default(), Edges::default());
            let mut scratch = GraphScratch::default();
            all_pairs(&positions, &is_hand, 0.025, 0.04, &mut scratch, &mut a);
            grid(&positions, &is_hand, [0.025, 0.04], None, &mut scratch, &mut b);
            assert_eq!(a, b, "{n} particles");
            assert!(n < 100 || !a.is_empty());
        }
    }
}
