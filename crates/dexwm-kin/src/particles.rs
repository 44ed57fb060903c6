//! Hand particles: points fixed on the links' surfaces, chosen once at the
//! rest pose, so Φ(q) is one rigid transform per particle and particle `i`
//! is the same material point at every q.

use crate::error::{KinError, Result};
use crate::geometry::{ShapeKind, sample_surface};
use crate::hand::Hand;
use dexwm_cloud::farthest_point_sampling;
use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;

/// Particles as (link, point in the link frame).
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleSet {
    link: Vec<usize>,
    local: Vec<Point3<f64>>,
}

/// Samples closer than this inside another primitive are interior, not surface.
pub(crate) const INTERIOR_MARGIN: f64 = 5e-4;

impl ParticleSet {
    /// Draws `n` particles on `hand`: `spec.particles.surface_samples` points
    /// uniformly by (density-weighted) area over every link's geometry, minus
    /// those buried inside other primitives, then farthest-point sampling at
    /// the rest pose. Deterministic for the spec's seed.
    pub fn sample(hand: &Hand, n: usize) -> Result<Self> {
        let err = |reason: String| KinError::Particles { hand: hand.name().into(), reason };
        if n == 0 {
            return Err(err("the particle count must be at least 1".into()));
        }
        let model = hand.model();
        let spec = &hand.spec().particles;
        let poses = hand.link_poses(&hand.rest_q())?;
        // Every surface piece with its link, weighted area and world-frame pose.
        let mut pieces = Vec::new();
        for (l, link) in model.links().iter().enumerate() {
            let weight = spec.density.get(&link.name).copied().unwrap_or(1.0);
            if !(weight.is_finite() && weight >= 0.0) {
                return Err(err(format!("density of link {:?} must be a non-negative number", link.name)));
            }
            if weight == 0.0 {
                continue;
            }
            for (s, shape) in link.shapes.iter().enumerate() {
                let mesh = shape.surface();
                let area = mesh.area() * weight;
                if area > 0.0 {
                    pieces.push((l, s, mesh, area));
                }
            }
        }
        let total: f64 = pieces.iter().map(|p| p.3).sum();
        if total <= 0.0 {
            return Err(err("no link has surface geometry to put particles on".into()));
        }
        let samples = spec.surface_samples.max(n);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(spec.seed);
        // Mesh geometry has no inside test; its samples must instead be visible from
        // outside the hand (vendor meshes model motors and brackets inside their shells).
        let has_mesh =
            pieces.iter().any(|(l, s, _, _)| matches!(model.links()[*l].shapes[*s].kind, ShapeKind::Mesh(_)));
        let exterior = has_mesh.then(|| Exterior::new(pieces.iter().map(|(l, _, mesh, _)| (poses[*l], mesh))));
        let (mut link, mut local, mut world) = (Vec::new(), Vec::new(), Vec::new());
        for (l, s, mesh, area) in &pieces {
            let count = ((area / total) * samples as f64).round() as usize;
            let on_mesh = matches!(model.links()[*l].shapes[*s].kind, ShapeKind::Mesh(_));
            for p in sample_surface(mesh, count, &mut rng) {
                let w = poses[*l] * p;
                let buried = model.links().iter().enumerate().any(|(ol, other)| {
                    other.shapes.iter().enumerate().any(|(os, shape)| {
                        let itself = ol == *l && os == *s;
                        let mesh = matches!(shape.kind, ShapeKind::Mesh(_));
                        !itself && !mesh && shape.contains(&poses[ol].inverse_transform_point(&w), INTERIOR_MARGIN)
                    })
                }) || (on_mesh && exterior.as_ref().is_some_and(|e| !e.sees(&w)));
                if !buried {
                    link.push(*l);
                    local.push(p);
                    world.push([w.x as f32, w.y as f32, w.z as f32]);
                }
            }
        }
        if world.len() < n {
            return Err(err(format!("only {} surface samples for {n} particles; raise surface_samples", world.len())));
        }
        let chosen = farthest_point_sampling(&world, n, 0);
        Ok(Self { link: chosen.iter().map(|&i| link[i]).collect(), local: chosen.iter().map(|&i| local[i]).collect() })
    }

    /// Particles from explicit (link, local point) pairs.
    pub fn from_parts(link: Vec<usize>, local: Vec<Point3<f64>>) -> Option<Self> {
        (link.len() == local.len()).then_some(Self { link, local })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.link.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.link.is_empty()
    }

    /// Link of each particle.
    pub fn links(&self) -> &[usize] {
        &self.link
    }

    /// Position of each particle in its link frame.
    pub fn local_points(&self) -> &[Point3<f64>] {
        &self.local
    }

    /// World positions for link `poses` (from [`Hand::fk_into`]) into `out`.
    #[inline]
    pub fn place(&self, poses: &[Isometry3<f64>], out: &mut [[f32; 3]]) {
        for ((o, &l), p) in out.iter_mut().zip(&self.link).zip(&self.local) {
            let w = poses[l] * p;
            *o = [w.x as f32, w.y as f32, w.z as f32];
        }
    }

    /// World positions in f64.
    pub fn place_f64(&self, poses: &[Isometry3<f64>]) -> Vec<[f64; 3]> {
        self.link.iter().zip(&self.local).map(|(&l, p)| (poses[l] * p).coords.into()).collect()
    }
}

/// The hand's surfaces at the rest pose for a visibility test: a point is on
/// the outside when rays from it leave the hand without meeting a surface in
/// enough of a set of directions. One open direction is not enough: inner walls
/// of a shell seen through a slot or a screw hole would count as outside.
struct Exterior {
    mesh: Option<parry3d::shape::TriMesh>,
    directions: Vec<parry3d::math::Vector>,
}

impl Exterior {
    /// Directions spread over the sphere (a Fibonacci lattice).
    const DIRECTIONS: usize = 48;
    /// Open directions a point needs: a twelfth of the sphere, less than the
    /// eighth that the inside corner of a box (three faces meeting) sees, so
    /// concave corners of the outer surface stay outside.
    const MIN_OPEN: usize = 4;
    /// Rays start this far along their direction, off the point's own surface (m).
    const OFFSET: f64 = 2e-4;

    fn new<'a>(pieces: impl Iterator<Item = (Isometry3<f64>, &'a crate::geometry::TriMesh)>) -> Self {
        let (mut vertices, mut indices) = (Vec::new(), Vec::new());
        for (pose, mesh) in pieces {
            let base = vertices.len() as u32;
            vertices.extend(mesh.vertices.iter().map(|p| {
                let w = pose * p;
                parry3d::math::Vector::new(w.x as f32, w.y as f32, w.z as f32)
            }));
            indices.extend(mesh.triangles.iter().map(|t| t.map(|v| v + base)));
        }
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let directions = (0..Self::DIRECTIONS)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / Self::DIRECTIONS as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * i as f64;
                parry3d::math::Vector::new((r * a.cos()) as f32, (r * a.sin()) as f32, z as f32)
            })
            .collect();
        // A mesh the builder refuses (no triangles) hides nothing.
        Self { mesh: parry3d::shape::TriMesh::new(vertices, indices).ok(), directions }
    }

    fn sees(&self, p: &Point3<f64>) -> bool {
        use parry3d::query::{Ray, RayCast};
        let Some(mesh) = &self.mesh else { return true };
        let origin = parry3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32);
        self.directions
            .iter()
            .filter(|&&d| {
                let ray = Ray::new(origin + d * Self::OFFSET as f32, d);
                mesh.cast_local_ray(&ray, f32::MAX, false).is_none()
            })
            .take(Self::MIN_OPEN)
            .count()
            == Self::MIN_OPEN
    }
}
