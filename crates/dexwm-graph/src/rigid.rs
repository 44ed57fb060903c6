//! The rigid output of a model of one rigid object on a table: the predicted
//! particles replaced by the planar rigid motion of the object that fits them best.

/// Replaces `next` (the predicted positions of the object whose particles are
/// `prev` now) by the motion of `prev` as one rigid body upright on the table
/// that is closest to `next` in least squares: a turn about the vertical axis
/// through the centroid (the 2-D Kabsch angle, `atan2` of the summed cross and
/// dot products of the centred points), the centroid's move in the table plane,
/// and the mean vertical move. Exact when `next` is such a motion of `prev`.
///
/// Per-particle predictions of a rigid box carry non-rigid noise that a
/// rollout accumulates; a model trained through this projection spends none of
/// its capacity on it (`docs/models.md`, "A rigid output").
pub fn project_planar_rigid(prev: &[[f32; 3]], next: &mut [[f32; 3]]) {
    let n = prev.len().min(next.len());
    if n == 0 {
        return;
    }
    let mean = |pts: &[[f32; 3]]| {
        let mut m = [0.0f64; 3];
        for p in &pts[..n] {
            for k in 0..3 {
                m[k] += p[k] as f64;
            }
        }
        m.map(|v| v / n as f64)
    };
    let (a, b) = (mean(prev), mean(next));
    let (mut cross, mut dot) = (0.0f64, 0.0f64);
    for (p, q) in prev[..n].iter().zip(&next[..n]) {
        let (px, py) = (p[0] as f64 - a[0], p[1] as f64 - a[1]);
        let (qx, qy) = (q[0] as f64 - b[0], q[1] as f64 - b[1]);
        cross += px * qy - py * qx;
        dot += px * qx + py * qy;
    }
    let (s, c) = cross.atan2(dot).sin_cos();
    let dz = b[2] - a[2];
    for (p, q) in prev[..n].iter().zip(&mut next[..n]) {
        let (px, py) = (p[0] as f64 - a[0], p[1] as f64 - a[1]);
        *q = [(b[0] + c * px - s * py) as f32, (b[1] + s * px + c * py) as f32, (p[2] as f64 + dz) as f32];
    }
}
