//! Recorded hands as mesh sequences: one mesh per frame with a fixed
//! topology (a MANO-topology hand from a pose estimator, say), OBJ or PLY.
//! Hand particles are chosen once by FPS on the first frame's vertices and
//! tracked by vertex index, so a particle action is the displacement of its
//! vertex: the same displacement-field action the kinematic hands have.

use crate::error::{KinError, Result};
use dexwm_cloud::farthest_point_sampling;
use std::path::{Path, PathBuf};

/// The vertices of every frame of a recorded hand.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshSequence {
    /// The frame files, in order.
    pub files: Vec<PathBuf>,
    /// Vertex positions per frame (every frame has the same count).
    pub vertices: Vec<Vec<[f32; 3]>>,
}

impl MeshSequence {
    /// Reads every `.obj` and `.ply` file of `dir` in name order.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let err = |path: &Path, reason: String| KinError::MeshSequence { path: path.to_path_buf(), reason };
        let entries = std::fs::read_dir(dir).map_err(|source| KinError::Io { path: dir.to_path_buf(), source })?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
                matches!(ext.as_deref(), Some("obj" | "ply"))
            })
            .collect();
        files.sort();
        if files.len() < 2 {
            return Err(err(
                dir,
                format!("found {} mesh frames (OBJ or PLY); a sequence needs two or more", files.len()),
            ));
        }
        let mut vertices = Vec::with_capacity(files.len());
        for f in &files {
            let is_ply = f.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply"));
            let v: Vec<[f32; 3]> = if is_ply {
                dexwm_cloud::read_ply(f).map_err(|e| err(f, e.to_string()))?.points
            } else {
                obj_vertices(f)?
            };
            if let Some(first) = vertices.first().map(|v: &Vec<[f32; 3]>| v.len())
                && v.len() != first
            {
                return Err(err(
                    f,
                    format!("{} vertices, the first frame has {first}: the topology must not change", v.len()),
                ));
            }
            if v.iter().flatten().any(|c| !c.is_finite()) {
                return Err(err(f, "a vertex is not finite".into()));
            }
            vertices.push(v);
        }
        Ok(Self { files, vertices })
    }

    /// Indices of `n` vertices spread over the first frame by FPS: the hand particles.
    pub fn particle_vertices(&self, n: usize) -> Vec<usize> {
        farthest_point_sampling(&self.vertices[0], n, 0)
    }

    /// The positions of the chosen vertices in frame `t`.
    pub fn particles(&self, vertices: &[usize], t: usize) -> Vec<[f32; 3]> {
        vertices.iter().map(|&i| self.vertices[t][i]).collect()
    }
}

/// The `v` records of an OBJ file in file order (every vertex, referenced by a
/// face or not: the vertex index is the particle's identity).
fn obj_vertices(path: &Path) -> Result<Vec<[f32; 3]>> {
    let text = std::fs::read_to_string(path).map_err(|source| KinError::Io { path: path.to_path_buf(), source })?;
    let mut out = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut parts = line.split_whitespace();
        if parts.next() != Some("v") {
            continue;
        }
        let xyz: Vec<f32> =
            parts.take(3).map(|v| v.parse::<f32>()).collect::<std::result::Result<_, _>>().map_err(|e| {
                KinError::MeshSequence { path: path.to_path_buf(), reason: format!("line {}: {e}", line_no + 1) }
            })?;
        if xyz.len() != 3 {
            return Err(KinError::MeshSequence {
                path: path.to_path_buf(),
                reason: format!("line {}: a vertex needs three coordinates", line_no + 1),
            });
        }
        out.push([xyz[0], xyz[1], xyz[2]]);
    }
    if out.is_empty() {
        return Err(KinError::MeshSequence { path: path.to_path_buf(), reason: "no vertices".into() });
    }
    Ok(out)
}
