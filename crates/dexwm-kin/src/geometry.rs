//! Link geometry: URDF primitives and meshes, their surface as triangles,
//! area-uniform surface sampling and inside tests.

use crate::error::{KinError, Result};
use crate::model::{MeshResolver, pose_from_urdf};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::RngExt;
use std::path::Path;
use std::sync::Arc;

/// A triangle mesh in its own frame (scale already applied).
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Total surface area.
    pub fn area(&self) -> f64 {
        self.triangles.iter().map(|t| self.triangle_area(t)).sum()
    }

    fn triangle_area(&self, t: &[u32; 3]) -> f64 {
        let [a, b, c] = t.map(|i| self.vertices[i as usize]);
        (b - a).cross(&(c - a)).norm() * 0.5
    }
}

/// The form of one piece of link geometry, centred on its own frame.
#[derive(Debug, Clone, PartialEq)]
pub enum ShapeKind {
    /// Box with these half extents.
    Cuboid {
        /// Half extents along x, y, z.
        half: Vector3<f64>,
    },
    /// Sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// Cylinder along z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half of the length.
        half_length: f64,
    },
    /// Capsule along z: a cylinder of this length with hemispherical caps.
    Capsule {
        /// Radius.
        radius: f64,
        /// Half the length of the cylindrical part.
        half_length: f64,
    },
    /// Triangle mesh (shared between links that use the same file).
    Mesh(Arc<TriMesh>),
}

/// A piece of link geometry placed in its link's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    /// Pose of the shape in the link frame.
    pub pose: Isometry3<f64>,
    /// Its form.
    pub kind: ShapeKind,
}

impl Shape {
    /// Whether `p` (in the shape's link frame) lies inside the shape by more
    /// than `margin`. Meshes are never reported as containing a point.
    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        let l = self.pose.inverse_transform_point(p);
        match &self.kind {
            ShapeKind::Cuboid { half } => (0..3).all(|k| l[k].abs() < half[k] - margin),
            ShapeKind::Sphere { radius } => l.coords.norm() < radius - margin,
            ShapeKind::Cylinder { radius, half_length } => {
                l.z.abs() < half_length - margin && l.xy().coords.norm() < radius - margin
            }
            ShapeKind::Capsule { radius, half_length } => {
                let z = l.z.clamp(-half_length, *half_length);
                (l.coords - Vector3::new(0.0, 0.0, z)).norm() < radius - margin
            }
            ShapeKind::Mesh(_) => false,
        }
    }

    /// The surface as triangles in the link frame; curved primitives are
    /// tessellated finely enough for sampling (48 segments around).
    pub fn surface(&self) -> TriMesh {
        let local = match &self.kind {
            ShapeKind::Mesh(m) => (**m).clone(),
            ShapeKind::Cuboid { half } => cuboid_mesh(half),
            ShapeKind::Sphere { radius } => revolved(&arc_profile(*radius, 0.0, 24, true, true), 48),
            ShapeKind::Cylinder { radius, half_length } => {
                let (r, h) = (*radius, *half_length);
                revolved(&[(0.0, -h), (r, -h), (r, h), (0.0, h)], 48)
            }
            ShapeKind::Capsule { radius, half_length } => {
                let (r, h) = (*radius, *half_length);
                let mut profile = arc_profile(r, -h, 12, true, false);
                profile.extend(arc_profile(r, h, 12, false, true));
                revolved(&profile, 48)
            }
        };
        TriMesh { vertices: local.vertices.iter().map(|v| self.pose * v).collect(), triangles: local.triangles }
    }
}

fn cuboid_mesh(h: &Vector3<f64>) -> TriMesh {
    let vertices = (0..8)
        .map(|i| {
            Point3::new(
                if i & 1 == 0 { -h.x } else { h.x },
                if i & 2 == 0 { -h.y } else { h.y },
                if i & 4 == 0 { -h.z } else { h.z },
            )
        })
        .collect();
    let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let triangles = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
    TriMesh { vertices, triangles }
}

/// A quarter-circle profile (r, z) around centre z = `zc`: the lower quarter
/// (from the axis out) and/or the upper quarter (out to the axis).
fn arc_profile(r: f64, zc: f64, steps: usize, lower: bool, upper: bool) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let (from, to) = match (lower, upper) {
        (true, true) => (-90.0f64, 90.0f64),
        (true, false) => (-90.0, 0.0),
        (false, true) => (0.0, 90.0),
        (false, false) => return out,
    };
    let n = if lower && upper { 2 * steps } else { steps };
    for i in 0..=n {
        let a = (from + (to - from) * i as f64 / n as f64).to_radians();
        out.push((r * a.cos(), zc + r * a.sin()));
    }
    out
}

/// Revolves a profile of (radius, z) points about z into a closed mesh.
fn revolved(profile: &[(f64, f64)], segments: usize) -> TriMesh {
    let mut vertices = Vec::with_capacity(profile.len() * segments);
    for &(r, z) in profile {
        for s in 0..segments {
            let a = std::f64::consts::TAU * s as f64 / segments as f64;
            vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    let mut triangles = Vec::new();
    for i in 0..profile.len().saturating_sub(1) {
        for s in 0..segments {
            let t = (s + 1) % segments;
            let (a, b, c, d) = (i * segments + s, i * segments + t, (i + 1) * segments + t, (i + 1) * segments + s);
            triangles.push([a as u32, b as u32, c as u32]);
            triangles.push([a as u32, c as u32, d as u32]);
        }
    }
    // Degenerate triangles at the poles have zero area and are never sampled.
    TriMesh { vertices, triangles }
}

/// Samples `n` points uniformly by area on `mesh`.
pub fn sample_surface(mesh: &TriMesh, n: usize, rng: &mut impl rand::Rng) -> Vec<Point3<f64>> {
    let mut cdf = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0;
    for t in &mesh.triangles {
        total += mesh.triangle_area(t);
        cdf.push(total);
    }
    if total <= 0.0 || n == 0 {
        return Vec::new();
    }
    (0..n)
        .map(|_| {
            let pick = rng.random::<f64>() * total;
            let k = cdf.partition_point(|&c| c < pick).min(cdf.len() - 1);
            let [a, b, c] = mesh.triangles[k].map(|i| mesh.vertices[i as usize]);
            let (mut u, mut v) = (rng.random::<f64>(), rng.random::<f64>());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            a + (b - a) * u + (c - a) * v
        })
        .collect()
}

/// Builds a [`Shape`] from a URDF geometry element.
pub(crate) fn shape_from_urdf(
    origin: &urdf_rs::Pose,
    g: &urdf_rs::Geometry,
    urdf: &Path,
    element: &str,
    mesh_dir: &Path,
    resolver: &MeshResolver,
) -> Result<Shape> {
    let bad = |reason: String| KinError::Urdf { path: urdf.to_path_buf(), element: element.to_string(), reason };
    let positive = |what: &str, v: f64| {
        if v.is_finite() && v >= 0.0 { Ok(v) } else { Err(bad(format!("{what} {v} is not a non-negative number"))) }
    };
    let kind = match g {
        urdf_rs::Geometry::Box { size } => {
            let s = size.0;
            ShapeKind::Cuboid {
                half: Vector3::new(
                    positive("box size", s[0])?,
                    positive("box size", s[1])?,
                    positive("box size", s[2])?,
                ) / 2.0,
            }
        }
        urdf_rs::Geometry::Sphere { radius } => ShapeKind::Sphere { radius: positive("sphere radius", *radius)? },
        urdf_rs::Geometry::Cylinder { radius, length } => ShapeKind::Cylinder {
            radius: positive("cylinder radius", *radius)?,
            half_length: positive("cylinder length", *length)? / 2.0,
        },
        urdf_rs::Geometry::Capsule { radius, length } => ShapeKind::Capsule {
            radius: positive("capsule radius", *radius)?,
            half_length: positive("capsule length", *length)? / 2.0,
        },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let scale = scale.as_ref().map_or([1.0; 3], |s| s.0);
            if scale.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("mesh scale {scale:?} is not finite")));
            }
            let file = resolver.resolve(filename, mesh_dir).ok_or_else(|| KinError::Mesh {
                path: urdf.to_path_buf(),
                element: element.to_string(),
                mesh: filename.into(),
                reason: "package not found in the search path".into(),
            })?;
            ShapeKind::Mesh(Arc::new(read_mesh(&file, scale).map_err(|reason| KinError::Mesh {
                path: urdf.to_path_buf(),
                element: element.to_string(),
                mesh: file.clone(),
                reason,
            })?))
        }
    };
    Ok(Shape { pose: pose_from_urdf(origin), kind })
}

/// Loads an STL (binary or ASCII), OBJ or COLLADA (`.dae`) mesh, scaled per axis.
pub fn load_mesh(file: &Path, scale: [f64; 3]) -> Result<TriMesh> {
    read_mesh(file, scale).map_err(|reason| KinError::MeshFile { mesh: file.to_path_buf(), reason })
}

/// OBJ text with texture and normal indices dropped from the faces (`f 1/2/3`
/// becomes `f 1`): only positions are used, and mesh-loader refuses files whose
/// objects mix face formats (`1//1` in one, `1/1/1` in the next), as vendor
/// meshes do.
fn obj_positions_only(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    for line in bytes.split_inclusive(|&b| b == b'\n') {
        let body = line.trim_ascii_start();
        if !body.starts_with(b"f ") && !body.starts_with(b"f\t") {
            out.extend_from_slice(line);
            continue;
        }
        out.push(b'f');
        for token in body[1..].split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty()) {
            out.push(b' ');
            out.extend_from_slice(token.split(|&b| b == b'/').next().unwrap_or(token));
        }
        out.push(b'\n');
    }
    out
}

/// Runs `f`, turning a panic into `None` without printing it. mesh-loader's
/// COLLADA reader panics on some malformed documents (dangling references,
/// out-of-range indices, found by `dexwm-fuzz`); a hostile file must give an
/// error, not a crash. The panic hook is process-wide, so calls are serialised.
fn without_panicking<T>(f: impl FnOnce() -> T) -> Option<T> {
    static QUIET: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = QUIET.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    std::panic::set_hook(hook);
    result.ok()
}

/// Refuses COLLADA whose `count` attributes promise more items than the file
/// has bytes (every counted number takes at least one): mesh-loader sizes its
/// buffers from them before reading.
fn collada_counts_fit(bytes: &[u8]) -> std::result::Result<(), String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("unreadable COLLADA: not UTF-8 text: {e}"))?;
    let doc = roxmltree::Document::parse(text).map_err(|e| format!("unreadable COLLADA: {e}"))?;
    for node in doc.descendants().filter(|n| n.is_element()) {
        let Some(count) = node.attribute("count") else { continue };
        let count: u64 = count
            .trim()
            .parse()
            .map_err(|_| format!("unreadable COLLADA: <{}> count {count:?} is not a count", node.tag_name().name()))?;
        let stride: u64 = node.attribute("stride").and_then(|s| s.trim().parse().ok()).unwrap_or(1).max(1);
        if count.saturating_mul(stride) > bytes.len() as u64 {
            return Err(format!(
                "unreadable COLLADA: <{}> promises {count} items of {stride}; the file has {} bytes",
                node.tag_name().name(),
                bytes.len()
            ));
        }
    }
    Ok(())
}

/// Reads a mesh through mesh-loader (the reader of openrr's URDF tools):
/// STL, OBJ and COLLADA, the formats URDFs name. COLLADA's `<unit meter>` is
/// applied; its `<up_axis>` is not (mesh-loader reads meshes as Z-up).
fn read_mesh(file: &Path, scale: [f64; 3]) -> std::result::Result<TriMesh, String> {
    if !file.is_file() {
        return Err("file not found".into());
    }
    let ext = file.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    let bytes = std::fs::read(file).map_err(|e| e.to_string())?;
    // Materials of OBJ files are not needed: never open the files they name.
    let no_files = |p: &Path| Err(std::io::Error::other(format!("{} not read", p.display())));
    let loader = mesh_loader::Loader::default();
    let scene = match ext.as_str() {
        "stl" => loader.load_stl_from_slice(&bytes, file).map_err(|e| format!("unreadable STL: {e}"))?,
        "obj" => loader
            .load_obj_from_slice_with_reader(&obj_positions_only(&bytes), file, no_files)
            .map_err(|e| format!("unreadable OBJ: {e}"))?,
        "dae" => {
            collada_counts_fit(&bytes)?;
            without_panicking(|| loader.load_collada_from_slice(&bytes, file))
                .ok_or("unreadable COLLADA: the reader failed on a malformed document")?
                .map_err(|e| format!("unreadable COLLADA: {e}"))?
        }
        other => return Err(format!("unsupported mesh format {other:?} (STL, OBJ and COLLADA .dae are read)")),
    };
    let s = |p: &[f32; 3]| Point3::new(p[0] as f64 * scale[0], p[1] as f64 * scale[1], p[2] as f64 * scale[2]);
    let mut mesh = TriMesh { vertices: Vec::new(), triangles: Vec::new() };
    for m in &scene.meshes {
        let base = mesh.vertices.len() as u32;
        if let Some(f) = m.faces.iter().find(|f| f.iter().any(|&i| i as usize >= m.vertices.len())) {
            return Err(format!("mesh {:?}: face {f:?} indexes past its {} vertices", m.name, m.vertices.len()));
        }
        mesh.vertices.extend(m.vertices.iter().map(s));
        mesh.triangles.extend(m.faces.iter().map(|f| f.map(|i| base + i)));
    }
    if mesh.triangles.is_empty() {
        return Err("mesh has no triangles".into());
    }
    if let Some(t) = mesh.triangles.iter().find(|t| t.iter().any(|&i| i as usize >= mesh.vertices.len())) {
        return Err(format!("triangle {t:?} indexes past the {} vertices", mesh.vertices.len()));
    }
    if mesh.vertices.iter().any(|v| !v.coords.iter().all(|c| c.is_finite())) {
        return Err("mesh has non-finite vertices".into());
    }
    Ok(mesh)
}
