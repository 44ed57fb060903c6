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

/// Loads an STL (binary or ASCII) or OBJ mesh, scaled per axis.
pub fn load_mesh(file: &Path, scale: [f64; 3]) -> Result<TriMesh> {
    read_mesh(file, scale).map_err(|reason| KinError::MeshFile { mesh: file.to_path_buf(), reason })
}

fn read_mesh(file: &Path, scale: [f64; 3]) -> std::result::Result<TriMesh, String> {
    if !file.is_file() {
        return Err("file not found".into());
    }
    let ext = file.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    let s = |p: [f64; 3]| Point3::new(p[0] * scale[0], p[1] * scale[1], p[2] * scale[2]);
    let mesh = match ext.as_str() {
        "stl" => {
            let mut f = std::fs::File::open(file).map_err(|e| e.to_string())?;
            let m = stl_io::read_stl(&mut f).map_err(|e| format!("unreadable STL: {e}"))?;
            TriMesh {
                vertices: m.vertices.iter().map(|v| s([v[0] as f64, v[1] as f64, v[2] as f64])).collect(),
                triangles: m.faces.iter().map(|f| f.vertices.map(|i| i as u32)).collect(),
            }
        }
        "obj" => {
            let opts =
                tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true };
            let (models, _materials) = tobj::load_obj(file, &opts).map_err(|e| format!("unreadable OBJ: {e}"))?;
            let mut mesh = TriMesh { vertices: Vec::new(), triangles: Vec::new() };
            for m in models {
                let base = mesh.vertices.len() as u32;
                mesh.vertices
                    .extend(m.mesh.positions.chunks_exact(3).map(|p| s([p[0] as f64, p[1] as f64, p[2] as f64])));
                mesh.triangles.extend(m.mesh.indices.chunks_exact(3).map(|t| [base + t[0], base + t[1], base + t[2]]));
            }
            mesh
        }
        other => return Err(format!("unsupported mesh format {other:?} (STL and OBJ are read)")),
    };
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
