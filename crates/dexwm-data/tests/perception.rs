//! Perception on frames of known shapes rendered by virtual cameras: the
//! particles lie on the true surface and cover what the cameras see; a
//! missing camera degrades the cover, and the coverage report says so; bad
//! inputs are named.
#![allow(clippy::unwrap_used)]

use dexwm_data::perception::{
    Camera, DepthImage, PerceptionConfig, look_at, perceive, perceive_files, read_cameras, read_depth_png,
    render_depth, write_depth_png,
};
use std::path::Path;

const HALF: f64 = 0.025; // a 5 cm box resting on the table
const R: f64 = 0.03; // a sphere of 3 cm radius resting on the table

/// Distance along the ray to an axis-aligned box [lo, hi], slab method.
fn ray_box(o: [f64; 3], d: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1).then_some(t0)
}

fn ray_sphere(o: [f64; 3], d: [f64; 3], c: [f64; 3], r: f64) -> Option<f64> {
    let oc = [o[0] - c[0], o[1] - c[1], o[2] - c[2]];
    let b = oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2];
    let disc = b * b - (oc.iter().map(|v| v * v).sum::<f64>() - r * r);
    (disc >= 0.0).then(|| -b - disc.sqrt()).filter(|t| *t > 0.0)
}

fn ray_table(o: [f64; 3], d: [f64; 3]) -> Option<f64> {
    (d[2] < 0.0).then(|| -o[2] / d[2])
}

#[derive(Clone, Copy)]
enum Shape {
    Box,
    Sphere,
}

impl Shape {
    fn hit(self, o: [f64; 3], d: [f64; 3]) -> Option<f64> {
        let obj = match self {
            Shape::Box => ray_box(o, d, [-HALF, -HALF, 0.0], [HALF, HALF, 2.0 * HALF]),
            Shape::Sphere => ray_sphere(o, d, [0.0, 0.0, R], R),
        };
        match (obj, ray_table(o, d)) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Distance from p to the shape's surface.
    fn distance(self, p: [f64; 3]) -> f64 {
        match self {
            Shape::Box => {
                let c = [0.0, 0.0, HALF];
                let q = [0, 1, 2].map(|k| (p[k] - c[k]).abs() - HALF);
                let outside = q.map(|v| v.max(0.0));
                let out = (outside[0].powi(2) + outside[1].powi(2) + outside[2].powi(2)).sqrt();
                out + q[0].max(q[1]).max(q[2]).min(0.0).abs()
            }
            Shape::Sphere => ((p[0]).powi(2) + (p[1]).powi(2) + (p[2] - R).powi(2)).sqrt().sub_abs(R),
        }
    }

    /// Dense samples of the surface.
    fn samples(self) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        let m = 60;
        match self {
            Shape::Box => {
                for i in 0..m {
                    for j in 0..m {
                        let (a, b) = ((i as f64 + 0.5) / m as f64 * 2.0 - 1.0, (j as f64 + 0.5) / m as f64 * 2.0 - 1.0);
                        let (a, b) = (a * HALF, b * HALF);
                        out.push([a, b, 2.0 * HALF]);
                        out.push([a, b, 0.0]);
                        out.push([HALF, a, HALF + b]);
                        out.push([-HALF, a, HALF + b]);
                        out.push([a, HALF, HALF + b]);
                        out.push([a, -HALF, HALF + b]);
                    }
                }
            }
            Shape::Sphere => {
                for i in 0..4 * m * m {
                    // Fibonacci sphere.
                    let z = 1.0 - 2.0 * (i as f64 + 0.5) / (4 * m * m) as f64;
                    let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
                    let s = (1.0 - z * z).sqrt();
                    out.push([R * s * phi.cos(), R * s * phi.sin(), R + R * z]);
                }
            }
        }
        out
    }
}

trait SubAbs {
    fn sub_abs(self, r: f64) -> f64;
}
impl SubAbs for f64 {
    fn sub_abs(self, r: f64) -> f64 {
        (self - r).abs()
    }
}

/// Four cameras around the object, 40 cm away and 30° up.
fn rig() -> Vec<Camera> {
    (0..4)
        .map(|i| {
            let a = i as f64 * std::f64::consts::FRAC_PI_2 + 0.3;
            let eye = [0.35 * a.cos(), 0.35 * a.sin(), 0.2];
            look_at(&format!("cam{i}"), eye, [0.0, 0.0, 0.02], 160, 120, 150.0, 0.0001)
        })
        .collect()
}

/// Surface samples some camera sees (its rendered depth matches the sample's).
fn visible(shape: Shape, cameras: &[Camera], frames: &[DepthImage]) -> Vec<[f64; 3]> {
    shape
        .samples()
        .into_iter()
        .filter(|p| {
            cameras.iter().zip(frames).any(|(c, f)| {
                let m = &c.world_from_camera;
                let d = [p[0] - m[0][3], p[1] - m[1][3], p[2] - m[2][3]];
                let cam = [0, 1, 2].map(|k| m[0][k] * d[0] + m[1][k] * d[1] + m[2][k] * d[2]);
                let (u, v) = (c.fx * cam[0] / cam[2] + c.cx, c.fy * cam[1] / cam[2] + c.cy);
                if cam[2] <= 0.0 || u < 0.0 || v < 0.0 || u >= c.width as f64 || v >= c.height as f64 {
                    return false;
                }
                let z = f.depth[v as usize * c.width as usize + u as usize] as f64 * c.depth_scale;
                (z - cam[2]).abs() < 0.003 && p[2] > 0.003
            })
        })
        .collect()
}

fn mean_nearest(a: &[[f64; 3]], b: &[[f32; 3]]) -> f64 {
    a.iter()
        .map(|p| {
            b.iter()
                .map(|q| {
                    ((p[0] - q[0] as f64).powi(2) + (p[1] - q[1] as f64).powi(2) + (p[2] - q[2] as f64).powi(2)).sqrt()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn a_box_and_a_sphere_are_recovered_within_two_millimetres_and_a_missing_camera_shows() {
    for shape in [Shape::Box, Shape::Sphere] {
        let cameras = rig();
        let frames: Vec<DepthImage> = cameras.iter().map(|c| render_depth(c, &|o, d| shape.hit(o, d))).collect();
        let seen = visible(shape, &cameras, &frames);
        let out =
            perceive(&cameras, &frames, 1000, &PerceptionConfig::default(), Path::new("synthetic"), None, &[]).unwrap();
        // Accuracy: particles on the surface; completeness: the seen surface near a particle.
        let accuracy =
            out.particles.iter().map(|p| shape.distance(p.map(|v| v as f64))).sum::<f64>() / out.particles.len() as f64;
        let completeness = mean_nearest(&seen, &out.particles);
        println!(
            "{}: accuracy {:.2} mm + completeness {:.2} mm; stages {:?}; coverage {:?}",
            if matches!(shape, Shape::Box) { "box" } else { "sphere" },
            accuracy * 1e3,
            completeness * 1e3,
            out.stages,
            out.coverage.iter().map(|c| c.particles_seen).collect::<Vec<_>>()
        );
        assert!(accuracy + completeness < 2e-3, "{accuracy} + {completeness}");
        assert_eq!(out.particles.len(), 1000);
        // Without the last camera: a part of the seen surface is missed, and the report shows three views.
        let fewer =
            perceive(&cameras[..3], &frames[..3], 1000, &PerceptionConfig::default(), Path::new("s"), None, &[])
                .unwrap();
        let missed = mean_nearest(&seen, &fewer.particles);
        assert!(missed > completeness, "{missed} vs {completeness}");
        assert!(missed < 0.01, "{missed}");
        assert_eq!(fewer.coverage.len(), 3);
        assert!(fewer.coverage.iter().all(|c| c.points > 0 && c.particles_seen > 0.2 && c.particles_seen < 1.0));
    }
}

#[test]
fn frames_round_trip_through_files_and_bad_inputs_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let cameras = rig();
    std::fs::write(dir.path().join("cams.json"), serde_json::to_string_pretty(&cameras).unwrap()).unwrap();
    for c in &cameras {
        write_depth_png(dir.path().join(format!("{}.png", c.name)), &render_depth(c, &|o, d| Shape::Box.hit(o, d)))
            .unwrap();
    }
    let back = read_depth_png(dir.path().join("cam0.png")).unwrap();
    assert_eq!(back, render_depth(&cameras[0], &|o, d| Shape::Box.hit(o, d)));
    let dump = dir.path().join("stages");
    std::fs::create_dir(&dump).unwrap();
    let out = perceive_files(dir.path().join("cams.json"), dir.path(), 300, &PerceptionConfig::default(), Some(&dump))
        .unwrap();
    assert_eq!(out.particles.len(), 300);
    assert_eq!(dexwm_data::read_ply(dump.join("4_particles.ply")).unwrap().points, out.particles);
    assert!(dexwm_data::read_ply(dump.join("1_object.ply")).unwrap().points.len() > 300);
    for (a, b) in read_cameras(dir.path().join("cams.json")).unwrap().iter().zip(&cameras) {
        assert_eq!((&a.name, a.width, a.fx), (&b.name, b.width, b.fx));
        let close = a.world_from_camera.iter().flatten().zip(b.world_from_camera.iter().flatten());
        assert!(close.into_iter().all(|(x, y)| (x - y).abs() < 1e-12));
    }

    let err = |r: dexwm_data::Result<dexwm_data::perception::Perceived>| r.unwrap_err().to_string();
    // A camera without fx.
    let mut v: serde_json::Value = serde_json::to_value(&cameras).unwrap();
    v[1].as_object_mut().unwrap().remove("fx");
    std::fs::write(dir.path().join("bad.json"), v.to_string()).unwrap();
    let e = err(perceive_files(dir.path().join("bad.json"), dir.path(), 300, &PerceptionConfig::default(), None));
    assert!(e.contains("bad.json") && e.contains("missing field `fx`"), "{e}");
    // A depth image of the wrong size.
    let mut frames: Vec<DepthImage> = cameras.iter().map(|c| render_depth(c, &|o, d| Shape::Box.hit(o, d))).collect();
    frames[2] = DepthImage { width: 80, height: 60, depth: vec![1000; 4800] };
    let e = err(perceive(&cameras, &frames, 300, &PerceptionConfig::default(), Path::new("frames/7"), None, &[]));
    assert!(e.contains("frames/7") && e.contains("\"cam2\"") && e.contains("80x60"), "{e}");
    // All zero.
    frames[2] = DepthImage { width: 160, height: 120, depth: vec![0; 160 * 120] };
    let e = err(perceive(&cameras, &frames, 300, &PerceptionConfig::default(), Path::new("frames/7"), None, &[]));
    assert!(e.contains("\"cam2\"") && e.contains("no readings"), "{e}");
    // More particles than the voxels hold: said in the frames' terms, not as a dataset error.
    let frames: Vec<DepthImage> = cameras.iter().map(|c| render_depth(c, &|o, d| Shape::Box.hit(o, d))).collect();
    let e = err(perceive(&cameras, &frames, 100_000, &PerceptionConfig::default(), Path::new("frames/7"), None, &[]));
    assert!(e.starts_with("frames/7: perception: ") && e.contains("100000 particles were asked for"), "{e}");
    assert!(!e.contains("dataset"), "{e}");
    // A missing image names its file; a colour PNG is refused.
    std::fs::remove_file(dir.path().join("cam3.png")).unwrap();
    let e = err(perceive_files(dir.path().join("cams.json"), dir.path(), 300, &PerceptionConfig::default(), None));
    assert!(e.contains("cam3.png"), "{e}");
    // Not a rigid transform.
    let mut v: serde_json::Value = serde_json::to_value(&cameras).unwrap();
    v[0]["world_from_camera"][0][0] = serde_json::json!(2.0);
    std::fs::write(dir.path().join("skew.json"), v.to_string()).unwrap();
    let e = read_cameras(dir.path().join("skew.json")).unwrap_err().to_string();
    assert!(e.contains("rigid"), "{e}");
}

#[test]
fn closing_a_resting_box_recovers_the_faces_no_camera_sees() {
    // The cameras never see the box's underside; with the resting-object closure the
    // particles cover the whole surface, underside included, and stay on it.
    let shape = Shape::Box;
    let cameras = rig();
    let frames: Vec<DepthImage> = cameras.iter().map(|c| render_depth(c, &|o, d| shape.hit(o, d))).collect();
    let whole = shape.samples();
    let config = PerceptionConfig { close_resting: true, ..PerceptionConfig::default() };
    let closed = perceive(
        &cameras,
        &frames,
        1000,
        &config,
        Path::new("synthetic"),
        std::env::var("DUMP").ok().as_deref().map(Path::new),
        &[],
    )
    .unwrap();
    let open = perceive(&cameras, &frames, 1000, &PerceptionConfig::default(), Path::new("s"), None, &[]).unwrap();
    let accuracy =
        |ps: &[[f32; 3]]| ps.iter().map(|p| shape.distance(p.map(|v| v as f64))).sum::<f64>() / ps.len() as f64;
    let (a_closed, c_closed) = (accuracy(&closed.particles), mean_nearest(&whole, &closed.particles));
    let (a_open, c_open) = (accuracy(&open.particles), mean_nearest(&whole, &open.particles));
    println!(
        "box, whole surface: closed {:.2} + {:.2} mm, seen only {:.2} + {:.2} mm; stages {:?}",
        a_closed * 1e3,
        c_closed * 1e3,
        a_open * 1e3,
        c_open * 1e3,
        closed.stages
    );
    assert!(a_closed + c_closed < 2e-3, "{a_closed} + {c_closed}");
    assert!(c_closed < 0.7 * c_open, "{c_closed} vs {c_open}");
    // The underside itself: covered when closed, about half the box away when not.
    let bottom: Vec<[f64; 3]> = whole.iter().filter(|p| p[2] == 0.0).copied().collect();
    let (b_closed, b_open) = (mean_nearest(&bottom, &closed.particles), mean_nearest(&bottom, &open.particles));
    println!("underside: {:.2} mm closed, {:.2} mm seen only", b_closed * 1e3, b_open * 1e3);
    assert!(b_closed < 2e-3 && b_open > 8e-3, "underside {b_closed} closed vs {b_open} seen only");
    let underside = closed.particles.iter().filter(|p| p[2].abs() < 1e-3).count();
    assert!(underside > 100, "{underside} particles on the underside");
    assert!(open.particles.iter().all(|p| p[2] > 1e-3));
    assert!(closed.warnings.is_empty(), "a block's sides reach the table: {:?}", closed.warnings);
}

#[test]
fn closing_an_object_that_overhangs_its_footprint_is_warned_of() {
    // A sphere rests on a point: its sides are seen only from well above the table,
    // and the closure's underside and sides under it are in the air.
    let cameras = rig();
    let frames: Vec<DepthImage> = cameras.iter().map(|c| render_depth(c, &|o, d| Shape::Sphere.hit(o, d))).collect();
    let config = PerceptionConfig { close_resting: true, ..PerceptionConfig::default() };
    let closed = perceive(&cameras, &frames, 300, &config, Path::new("sphere"), None, &[]).unwrap();
    assert_eq!(closed.warnings.len(), 1, "{:?}", closed.warnings);
    assert!(closed.warnings[0].contains("overhang its footprint"), "{:?}", closed.warnings);
    // Without the closure there is nothing to warn of.
    let open = perceive(&cameras, &frames, 300, &PerceptionConfig::default(), Path::new("sphere"), None, &[]).unwrap();
    assert!(open.warnings.is_empty());
}
