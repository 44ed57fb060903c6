//! The pseudo-real domain: the clay observed the way a lab observes it.
//! Virtual depth cameras ray-cast the clay's surface (a sphere around every
//! clay particle), the hand occludes it (spheres around its particles), a
//! RealSense-like noise model perturbs the depths (depth-proportional noise,
//! dropouts at grazing angles and at random, quantisation), and the
//! perception pipeline of dexwm-data turns the frames into particles without
//! correspondence. Episodes collected this way are written with domain
//! `real` and `object_correspondence = false`, and the clay is given a
//! documented material gap from the robot data's defaults.

use crate::error::{Result, SimError};
use dexwm_data::perception::{Camera, DepthImage, PerceptionConfig, look_at, perceive};
use rand::RngExt;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// How the pseudo-real domain observes and how its clay differs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PseudoRealConfig {
    /// The camera rig (default: four 320 x 240 cameras around the block, 30 cm out, 20 cm up).
    pub cameras: Vec<Camera>,
    /// Radius of the sphere around each clay particle that makes the rendered surface (m).
    pub surface_radius: f64,
    /// Points sampled on the hand's surface for occlusion and masking.
    pub hand_points: usize,
    /// Radius of the spheres around those points that occlude the clay (m).
    pub hand_radius: f64,
    /// Depth noise: standard deviation = `noise_floor` + `noise_per_metre` × depth (m).
    pub noise_floor: f64,
    /// Depth noise growth per metre of depth.
    pub noise_per_metre: f64,
    /// Readings where the ray meets the surface more obliquely than this are dropped (degrees).
    pub grazing_limit_deg: f64,
    /// Fraction of pixels dropped at random.
    pub dropout: f64,
    /// Perception of the frames (its `exclude_radius` masks the hand).
    pub perception: PerceptionConfig,
    /// Young's modulus of the pseudo-real clay relative to the config's (the sim-to-real gap).
    pub youngs_modulus_scale: f64,
    /// Yield stress of the pseudo-real clay relative to the config's.
    pub yield_stress_scale: f64,
}

/// The default rig: four cameras looking at the block centre from four sides.
pub fn default_rig() -> Vec<Camera> {
    (0..4)
        .map(|i| {
            let a = i as f64 * std::f64::consts::FRAC_PI_2 + 0.3;
            look_at(&format!("cam{i}"), [0.3 * a.cos(), 0.3 * a.sin(), 0.2], [0.0, 0.0, 0.015], 320, 240, 300.0, 1e-4)
        })
        .collect()
}

impl Default for PseudoRealConfig {
    fn default() -> Self {
        Self {
            cameras: default_rig(),
            surface_radius: 0.003,
            hand_points: 1500,
            hand_radius: 0.006,
            noise_floor: 0.0002,
            noise_per_metre: 0.002,
            grazing_limit_deg: 80.0,
            dropout: 0.02,
            // The hand mask reaches past the hand spheres by four standard deviations of depth noise.
            // The clay rests on the table: its underside and hidden sides are closed.
            perception: PerceptionConfig {
                exclude_radius: 0.01,
                table_margin: 0.004,
                close_resting: true,
                ..PerceptionConfig::default()
            },
            youngs_modulus_scale: 0.8,
            yield_stress_scale: 1.3,
        }
    }
}

/// Spheres in a uniform grid, for ray casting.
struct Spheres {
    centres: Vec<[f64; 3]>,
    radius: Vec<f64>,
    cell: f64,
    lo: [f64; 3],
    dims: [i64; 3],
    cells: HashMap<[i64; 3], Vec<u32>>,
}

impl Spheres {
    fn new(groups: &[(&[[f32; 3]], f64)]) -> Self {
        let (mut centres, mut radius) = (Vec::new(), Vec::new());
        for (points, r) in groups {
            for p in *points {
                centres.push(p.map(|v| v as f64));
                radius.push(*r);
            }
        }
        let cell = radius.iter().copied().fold(1e-4, f64::max) * 2.0;
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for c in &centres {
            for k in 0..3 {
                lo[k] = lo[k].min(c[k] - cell);
                hi[k] = hi[k].max(c[k] + cell);
            }
        }
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell).ceil() as i64).max(1));
        let mut cells: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        for (i, c) in centres.iter().enumerate() {
            let r = radius[i];
            let a = [0, 1, 2].map(|k| ((c[k] - r - lo[k]) / cell).floor() as i64);
            let b = [0, 1, 2].map(|k| ((c[k] + r - lo[k]) / cell).floor() as i64);
            for x in a[0]..=b[0] {
                for y in a[1]..=b[1] {
                    for z in a[2]..=b[2] {
                        cells.entry([x, y, z]).or_default().push(i as u32);
                    }
                }
            }
        }
        Self { centres, radius, cell, lo, dims, cells }
    }

    /// Nearest hit along the ray: its distance and the index of the sphere hit.
    fn cast(&self, o: [f64; 3], d: [f64; 3]) -> Option<(f64, usize)> {
        // Clip the ray to the grid's box, then walk its cells (Amanatides–Woo).
        let hi = [0, 1, 2].map(|k| self.lo[k] + self.dims[k] as f64 * self.cell);
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            let (a, b) = ((self.lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t0 > t1 {
            return None;
        }
        let start = [0, 1, 2].map(|k| o[k] + d[k] * (t0 + 1e-9));
        let mut cell =
            [0, 1, 2].map(|k| (((start[k] - self.lo[k]) / self.cell).floor() as i64).clamp(0, self.dims[k] - 1));
        let step = d.map(|v| if v > 0.0 { 1 } else { -1 });
        let mut t_max = [0, 1, 2].map(|k| {
            let edge = self.lo[k] + (cell[k] + i64::from(d[k] > 0.0)) as f64 * self.cell;
            if d[k] == 0.0 { f64::INFINITY } else { (edge - o[k]) / d[k] }
        });
        let t_delta = d.map(|v| if v == 0.0 { f64::INFINITY } else { self.cell / v.abs() });
        let mut best: Option<(f64, usize)> = None;
        loop {
            if let Some(list) = self.cells.get(&cell) {
                for &i in list {
                    let (c, r) = (self.centres[i as usize], self.radius[i as usize]);
                    let oc = [o[0] - c[0], o[1] - c[1], o[2] - c[2]];
                    let b = oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2];
                    let disc = b * b - (oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - r * r);
                    if disc >= 0.0 {
                        let t = -b - disc.sqrt();
                        if t > 0.0 && best.is_none_or(|(bt, _)| t < bt) {
                            best = Some((t, i as usize));
                        }
                    }
                }
            }
            let next = t_max.iter().copied().fold(f64::INFINITY, f64::min);
            // A hit before the next cell boundary cannot be beaten by later cells.
            if best.is_some_and(|(t, _)| t <= next) || next > t1 {
                return best;
            }
            let k = (0..3).min_by(|&a, &b| t_max[a].total_cmp(&t_max[b])).unwrap_or(0);
            cell[k] += step[k];
            if cell[k] < 0 || cell[k] >= self.dims[k] {
                return best;
            }
            t_max[k] += t_delta[k];
        }
    }
}

/// Renders every camera's noisy depth image of `clay` (world particles)
/// occluded by `hand` on the table at z = 0.
pub fn render_frames(
    config: &PseudoRealConfig,
    clay: &[[f32; 3]],
    hand: &[[f32; 3]],
    rng: &mut impl rand::Rng,
) -> Result<Vec<DepthImage>> {
    let spheres = Spheres::new(&[(clay, config.surface_radius), (hand, config.hand_radius)]);
    let cos_limit = config.grazing_limit_deg.to_radians().cos();
    let unit = Normal::new(0.0, 1.0)
        .map_err(|e| SimError::Config { what: "pseudo_real noise".into(), reason: e.to_string() })?;
    let mut frames = Vec::with_capacity(config.cameras.len());
    for cam in &config.cameras {
        let axis = [cam.world_from_camera[0][2], cam.world_from_camera[1][2], cam.world_from_camera[2][2]];
        let mut depth = vec![0u16; (cam.width * cam.height) as usize];
        for v in 0..cam.height {
            for u in 0..cam.width {
                let (o, d) = cam.ray(u as f64, v as f64);
                let table = (d[2] < 0.0).then(|| -o[2] / d[2]);
                let (t, normal) = match (spheres.cast(o, d), table) {
                    (Some((t, i)), tab) if tab.is_none_or(|tt| t < tt) => {
                        let p = [0, 1, 2].map(|k| o[k] + d[k] * t);
                        let c = spheres.centres[i];
                        let n = [0, 1, 2].map(|k| (p[k] - c[k]) / spheres.radius[i]);
                        (t, n)
                    }
                    (_, Some(tt)) => (tt, [0.0, 0.0, 1.0]),
                    _ => continue,
                };
                let facing = -(d[0] * normal[0] + d[1] * normal[1] + d[2] * normal[2]);
                if facing < cos_limit || rng.random::<f64>() < config.dropout {
                    continue;
                }
                let z = t * (d[0] * axis[0] + d[1] * axis[1] + d[2] * axis[2]);
                let z = z + (config.noise_floor + config.noise_per_metre * z) * unit.sample(rng);
                let units = (z / cam.depth_scale).round();
                if units > 0.0 && units < u16::MAX as f64 {
                    depth[(v * cam.width + u) as usize] = units as u16;
                }
            }
        }
        frames.push(DepthImage { width: cam.width, height: cam.height, depth });
    }
    Ok(frames)
}

/// The clay as the pseudo-real domain sees it: `n` particles perceived from
/// rendered, noisy frames, the hand masked out.
pub fn observe(
    config: &PseudoRealConfig,
    clay: &[[f32; 3]],
    hand: &[[f32; 3]],
    n: usize,
    rng: &mut impl rand::Rng,
) -> Result<Vec<[f32; 3]>> {
    let frames = render_frames(config, clay, hand, rng)?;
    let seen = perceive(&config.cameras, &frames, n, &config.perception, Path::new("<pseudo-real frame>"), None, hand)?;
    Ok(seen.particles)
}
