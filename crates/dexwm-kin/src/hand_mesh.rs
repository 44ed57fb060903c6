//! A kinematic hand's surface as one triangle mesh of fixed topology: every
//! link's geometry tessellated, each vertex attached to its link, vertices
//! buried inside another primitive left out. Posed at any q it is what a
//! hand-pose estimator gives for a recorded human hand (a fixed-topology mesh
//! per frame, MANO for instance), so simulated "human" demonstrations can take
//! their particles exactly as recorded ones do: by FPS on the first frame's
//! vertices, tracked by vertex index ([`crate::MeshSequence`]).

use crate::error::{KinError, Result};
use crate::geometry::ShapeKind;
use crate::hand::Hand;
use crate::particles::{INTERIOR_MARGIN, ParticleSet};
use dexwm_cloud::farthest_point_sampling;
use nalgebra::Point3;
use std::io::Write;
use std::path::Path;

/// The surface mesh of a hand: vertices as (link, point in the link frame).
#[derive(Debug, Clone, PartialEq)]
pub struct HandMesh {
    link: Vec<usize>,
    local: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
}

impl HandMesh {
    /// Tessellates every shape of every link of `hand` (at its rest pose, to
    /// decide which vertices are buried in other primitives).
    pub fn new(hand: &Hand) -> Result<Self> {
        let model = hand.model();
        let poses = hand.link_poses(&hand.rest_q())?;
        let (mut link, mut local, mut triangles) = (Vec::new(), Vec::new(), Vec::new());
        for (l, lk) in model.links().iter().enumerate() {
            for (s, shape) in lk.shapes.iter().enumerate() {
                let mesh = shape.surface();
                // Keep the vertices on the outer surface; renumber them.
                let mut index = vec![u32::MAX; mesh.vertices.len()];
                for (v, p) in mesh.vertices.iter().enumerate() {
                    let w = poses[l] * p;
                    let buried = model.links().iter().enumerate().any(|(ol, other)| {
                        other.shapes.iter().enumerate().any(|(os, o)| {
                            let itself = ol == l && os == s;
                            !itself
                                && !matches!(o.kind, ShapeKind::Mesh(_))
                                && o.contains(&poses[ol].inverse_transform_point(&w), INTERIOR_MARGIN)
                        })
                    });
                    if !buried {
                        index[v] = local.len() as u32;
                        link.push(l);
                        local.push(*p);
                    }
                }
                triangles.extend(
                    mesh.triangles
                        .iter()
                        .map(|t| t.map(|v| index[v as usize]))
                        .filter(|t| t.iter().all(|&v| v != u32::MAX)),
                );
            }
        }
        if local.is_empty() {
            return Err(KinError::Particles {
                hand: hand.name().into(),
                reason: "no link has surface geometry".into(),
            });
        }
        Ok(Self { link, local, triangles })
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.local.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.local.is_empty()
    }

    /// Triangles as vertex indices (the same at every pose).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The vertices posed at `q`, in the world frame.
    pub fn vertices(&self, hand: &Hand, q: &[f64]) -> Result<Vec<[f32; 3]>> {
        let poses = hand.link_poses(q)?;
        Ok(self
            .link
            .iter()
            .zip(&self.local)
            .map(|(&l, p)| {
                let w = poses[l] * p;
                [w.x as f32, w.y as f32, w.z as f32]
            })
            .collect())
    }

    /// `n` vertices as hand particles: FPS on the vertices posed at `q0` (a
    /// demonstration's first frame), exactly as [`crate::MeshSequence::particle_vertices`]
    /// picks them from recorded frames. Returns the vertex indices and the particles.
    pub fn vertex_particles(&self, hand: &Hand, q0: &[f64], n: usize) -> Result<(Vec<usize>, ParticleSet)> {
        if n == 0 || n > self.len() {
            return Err(KinError::Particles {
                hand: hand.name().into(),
                reason: format!("{n} particles asked of a {}-vertex mesh", self.len()),
            });
        }
        let chosen = farthest_point_sampling(&self.vertices(hand, q0)?, n, 0);
        let link = chosen.iter().map(|&i| self.link[i]).collect();
        let local = chosen.iter().map(|&i| self.local[i]).collect();
        // Equal lengths by construction.
        let set = ParticleSet::from_parts(link, local)
            .ok_or_else(|| KinError::Particles { hand: hand.name().into(), reason: "vertex selection".into() })?;
        Ok((chosen, set))
    }

    /// Writes the mesh posed at `q` as an OBJ file (`v` records in vertex order,
    /// shortest round-trip digits, so a reader gets the same f32 positions back).
    pub fn write_obj(&self, hand: &Hand, q: &[f64], path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let io = |source| KinError::Io { path: path.to_path_buf(), source };
        let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
        writeln!(out, "# {} hand surface, {} vertices", hand.name(), self.len()).map_err(io)?;
        for v in self.vertices(hand, q)? {
            writeln!(out, "v {} {} {}", v[0], v[1], v[2]).map_err(io)?;
        }
        for t in &self.triangles {
            writeln!(out, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).map_err(io)?;
        }
        out.flush().map_err(io)
    }
}
