//! Radius graphs over particles, by a uniform cell grid: within each group
//! at the inner radius, between object and hand at the outer radius in both
//! directions, no self-loops. The Python training code builds its graphs
//! with this same function (through dexwm_py), so both sides agree.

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
}

fn cell_key(c: [i32; 3]) -> u64 {
    // 21 bits per axis, offset to non-negative.
    let f = |v: i32| ((v + (1 << 20)) as u64) & 0x1f_ffff;
    (f(c[0]) << 42) | (f(c[1]) << 21) | f(c[2])
}

/// Builds the edges of `positions` where `is_hand[i]` tells the group of
/// particle `i`. Edges are sorted by (source, target). With `max_neighbors`,
/// each target keeps its nearest incoming edges only.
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
    let coord =
        |p: &[f32; 3]| [(p[0] / cell).floor() as i32, (p[1] / cell).floor() as i32, (p[2] / cell).floor() as i32];
    scratch.keys.clear();
    scratch.keys.extend(positions.iter().map(|p| cell_key(coord(p))));
    scratch.order.clear();
    scratch.order.extend(0..n as u32);
    let GraphScratch { order, keys, sorted_keys, candidates, incoming, source_start } = scratch;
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
                        let same = is_hand[s_us] == is_hand[t];
                        let (r2, r) = if same { (ri2, radius_inner) } else { (ro2, radius_outer) };
                        if d2 < r2 {
                            candidates.push((d2, s, r));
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
    let start = source_start;
    start.clear();
    start.resize(n + 1, 0);
    for &(s, _, _) in incoming.iter() {
        start[s as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let e = incoming.len();
    out.source.resize(e, 0);
    out.target.resize(e, 0);
    out.radius.resize(e, 0.0);
    for &(s, t, r) in incoming.iter() {
        let k = start[s as usize];
        start[s as usize] += 1;
        (out.source[k], out.target[k], out.radius[k]) = (s, t, r);
    }
}
