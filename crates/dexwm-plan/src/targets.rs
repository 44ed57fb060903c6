//! Target shapes for reshaping: letters A to Z of clay with the volume of
//! the initial block (the paper uses X, R, T, A), and reachable targets made by
//! carrying out scripted skills in the simulator, or skills drawn at random
//! from the data collection's distribution ([`random_reachable`]).

use crate::closed_loop::Distances;
use crate::error::{PlanError, Result};
use dexwm_kin::farthest_point_sampling;
use dexwm_sim::{Obstacle, ReshapeSampler, ReshapingScene, ReshapingSetup, SkillPlacement, place_skill};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

/// Letters [`letter`] knows: A to Z (the paper uses X, R, T and A).
pub const LETTERS: [char; 26] = [
    'A', 'B', 'C', 'D', 'E', 'F', 'G', 'H', 'I', 'J', 'K', 'L', 'M', 'N', 'O', 'P', 'Q', 'R', 'S', 'T', 'U', 'V', 'W',
    'X', 'Y', 'Z',
];

/// Shape of a letter target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LetterConfig {
    /// Edge of the letter's square footprint (m).
    pub size: f64,
    /// Stroke width (m).
    pub stroke: f64,
    /// Volume of clay (m³): the initial block's, so the letter is reachable by moving clay.
    pub volume: f64,
    /// Points of the target cloud (the object particles the planner compares with).
    pub points: usize,
    /// Spacing of the dense lattice the points are chosen from (m).
    pub spacing: f64,
}

impl Default for LetterConfig {
    /// An 8 cm letter with 1.6 cm strokes of the default 5.5 × 5.5 × 4 cm block's clay.
    fn default() -> Self {
        Self { size: 0.08, stroke: 0.016, volume: 0.055 * 0.055 * 0.04, points: 300, spacing: 0.0015 }
    }
}

type Segment = [[f64; 2]; 2];

/// The segments joining consecutive points.
fn polyline(p: &[[f64; 2]]) -> Vec<Segment> {
    p.windows(2).map(|w| [w[0], w[1]]).collect()
}

/// Points on an elliptical arc about `c` with radii `r`, from angle `a0` to `a1` (degrees).
fn arc(c: [f64; 2], r: [f64; 2], a0: f64, a1: f64) -> Vec<[f64; 2]> {
    let n = (((a1 - a0).abs() / 15.0).ceil() as usize).max(2);
    (0..=n)
        .map(|k| {
            let a = (a0 + (a1 - a0) * k as f64 / n as f64).to_radians();
            [c[0] + r[0] * a.cos(), c[1] + r[1] * a.sin()]
        })
        .collect()
}

/// Strokes (centreline segments) of a capital letter in a unit square centred on
/// the origin, drawn as a sans-serif capital: straight strokes as segments,
/// bowls and curves as polylines every 15°.
fn strokes(c: char) -> Option<Vec<Segment>> {
    let cat = |parts: &[&[[f64; 2]]]| parts.iter().flat_map(|p| polyline(p)).collect::<Vec<_>>();
    let stem = [[-0.4, -0.5], [-0.4, 0.5]];
    Some(match c.to_ascii_uppercase() {
        'A' => vec![[[-0.5, -0.5], [0.0, 0.5]], [[0.0, 0.5], [0.5, -0.5]], [[-0.25, -0.05], [0.25, -0.05]]],
        'B' => cat(&[
            &stem,
            &[[-0.4, 0.5], [0.15, 0.5], [0.35, 0.38], [0.35, 0.12], [0.15, 0.0], [-0.4, 0.0]],
            &[[0.15, 0.0], [0.4, -0.12], [0.4, -0.38], [0.15, -0.5], [-0.4, -0.5]],
        ]),
        'C' => polyline(&arc([0.05, 0.0], [0.45, 0.5], 45.0, 315.0)),
        'D' => cat(&[
            &stem,
            &[[-0.4, 0.5], [0.05, 0.5], [0.35, 0.3], [0.45, 0.0], [0.35, -0.3], [0.05, -0.5], [-0.4, -0.5]],
        ]),
        'E' => cat(&[&stem, &[[-0.4, 0.5], [0.4, 0.5]], &[[-0.4, 0.0], [0.25, 0.0]], &[[-0.4, -0.5], [0.4, -0.5]]]),
        'F' => cat(&[&stem, &[[-0.4, 0.5], [0.4, 0.5]], &[[-0.4, 0.0], [0.25, 0.0]]]),
        'G' => {
            let mut p = arc([0.05, 0.0], [0.45, 0.5], 45.0, 330.0);
            p.extend([[0.45, -0.05], [0.1, -0.05]]);
            polyline(&p)
        }
        'H' => vec![stem, [[0.4, -0.5], [0.4, 0.5]], [[-0.4, 0.0], [0.4, 0.0]]],
        'I' => vec![[[0.0, -0.5], [0.0, 0.5]], [[-0.3, 0.5], [0.3, 0.5]], [[-0.3, -0.5], [0.3, -0.5]]],
        'J' => {
            let mut p = vec![[-0.1, 0.5], [0.3, 0.5], [0.3, -0.2]];
            p.extend(arc([0.0, -0.2], [0.3, 0.3], 0.0, -180.0));
            polyline(&p)
        }
        'K' => vec![stem, [[0.4, 0.5], [-0.4, -0.05]], [[-0.12, 0.14], [0.4, -0.5]]],
        'L' => cat(&[&stem, &[[-0.4, -0.5], [0.4, -0.5]]]),
        'M' => polyline(&[[-0.45, -0.5], [-0.45, 0.5], [0.0, -0.1], [0.45, 0.5], [0.45, -0.5]]),
        'N' => polyline(&[[-0.4, -0.5], [-0.4, 0.5], [0.4, -0.5], [0.4, 0.5]]),
        'O' => polyline(&arc([0.0, 0.0], [0.45, 0.5], 0.0, 360.0)),
        'P' => cat(&[&stem, &[[-0.4, 0.5], [0.2, 0.5], [0.4, 0.35], [0.4, 0.15], [0.2, 0.0], [-0.4, 0.0]]]),
        'Q' => {
            let mut s = polyline(&arc([0.0, 0.05], [0.45, 0.45], 0.0, 360.0));
            s.push([[0.1, -0.15], [0.5, -0.5]]);
            s
        }
        'R' => {
            let mut s = polyline(&[
                [-0.4, -0.5],
                [-0.4, 0.5],
                [0.15, 0.5],
                [0.4, 0.3],
                [0.4, 0.15],
                [0.15, -0.02],
                [-0.4, -0.02],
            ]);
            s.push([[0.05, -0.02], [0.45, -0.5]]);
            s
        }
        'S' => polyline(&[
            [0.4, 0.4],
            [0.2, 0.5],
            [-0.2, 0.5],
            [-0.4, 0.35],
            [-0.4, 0.15],
            [-0.2, 0.02],
            [0.2, -0.02],
            [0.4, -0.15],
            [0.4, -0.35],
            [0.2, -0.5],
            [-0.2, -0.5],
            [-0.4, -0.4],
        ]),
        'T' => vec![[[-0.5, 0.5], [0.5, 0.5]], [[0.0, 0.5], [0.0, -0.5]]],
        'U' => {
            let mut p = vec![[-0.4, 0.5], [-0.4, -0.1]];
            p.extend(arc([0.0, -0.1], [0.4, 0.4], 180.0, 360.0));
            p.push([0.4, 0.5]);
            polyline(&p)
        }
        'V' => polyline(&[[-0.5, 0.5], [0.0, -0.5], [0.5, 0.5]]),
        'W' => polyline(&[[-0.5, 0.5], [-0.25, -0.5], [0.0, 0.2], [0.25, -0.5], [0.5, 0.5]]),
        'X' => vec![[[-0.5, -0.5], [0.5, 0.5]], [[-0.5, 0.5], [0.5, -0.5]]],
        'Y' => vec![[[-0.45, 0.5], [0.0, 0.0]], [[0.45, 0.5], [0.0, 0.0]], [[0.0, 0.0], [0.0, -0.5]]],
        'Z' => polyline(&[[-0.4, 0.5], [0.4, 0.5], [-0.4, -0.5], [0.4, -0.5]]),
        _ => return None,
    })
}

fn segment_distance(p: [f64; 2], [a, b]: Segment) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt()
}

/// A letter of clay standing on the table, centred on the origin: the letter's
/// strokes (of width `stroke`, inside a `size` square) extruded to the height
/// that gives `volume`, filled with a lattice and reduced by farthest-point
/// sampling to `points` particles, as the simulator chooses its tracked particles.
pub fn letter(c: char, config: &LetterConfig) -> Result<Vec<[f32; 3]>> {
    let strokes =
        strokes(c).ok_or_else(|| PlanError::Input(format!("no letter target for {c:?}; known letters: A to Z")))?;
    let LetterConfig { size, stroke, volume, points, spacing } = *config;
    if !([size, stroke, volume, spacing].iter().all(|v| v.is_finite() && *v > 0.0) && stroke < size && points > 0) {
        return Err(PlanError::Input(format!(
            "letter needs positive sizes with stroke < size and points > 0: {config:?}"
        )));
    }
    // Stroke centrelines inset so the strokes stay in the square.
    let scale = size - stroke;
    let half = size / 2.0;
    let n = (size / spacing).ceil() as usize + 1;
    let mut footprint = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let p = [-half + i as f64 * spacing, -half + j as f64 * spacing];
            let unit = [p[0] / scale, p[1] / scale];
            if strokes.iter().any(|s| segment_distance(unit, *s) * scale <= stroke / 2.0) {
                footprint.push(p);
            }
        }
    }
    let area = footprint.len() as f64 * spacing * spacing;
    let height = volume / area;
    let layers = (height / spacing).round().max(1.0) as usize;
    let dz = height / layers as f64;
    let dense: Vec<[f32; 3]> = (0..=layers)
        .flat_map(|k| footprint.iter().map(move |p| [p[0] as f32, p[1] as f32, (k as f64 * dz) as f32]))
        .collect();
    if dense.len() < points {
        return Err(PlanError::Input(format!(
            "{} lattice points cannot give {points}; lower the spacing",
            dense.len()
        )));
    }
    let chosen = farthest_point_sampling(&dense, points, 0);
    Ok(chosen.into_iter().map(|i| dense[i]).collect())
}

/// Lattice spacings (m) at which [`letter_floor`] samples a letter again:
/// finer and coarser than the target's 1.5 mm, and the simulator's own clay
/// lattice (2.5 mm), from which it chooses its tracked particles.
pub const FLOOR_SPACINGS: [f64; 3] = [0.0013, 0.0017, 0.0025];

/// The same-shape floor of a letter target: CD + EMD between the letter of
/// `config` and the same letter filled with the lattices of [`FLOOR_SPACINGS`]
/// and reduced to as many points by the same sampling. Clay of exactly the
/// letter's shape scores about this much against the target, so a closed loop
/// cannot be asked to end below it.
pub fn letter_floor(c: char, config: &LetterConfig) -> Result<Vec<Distances>> {
    let target = letter(c, config)?;
    FLOOR_SPACINGS
        .iter()
        .map(|&spacing| Distances::between(&letter(c, &LetterConfig { spacing, ..*config })?, &target))
        .collect()
}

/// A scripted reachable target: skills carried out one after another on the initial block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachableTarget {
    /// File stem of the target.
    pub name: String,
    /// Built-in hand that carries out the skills, or the name of the hand of `urdf`.
    pub hand: String,
    /// A hand's URDF instead of a built-in one (relative paths from the script's folder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub urdf: Option<std::path::PathBuf>,
    /// The hand spec of `urdf`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_spec: Option<std::path::PathBuf>,
    /// The skills, placed relative to the observed clay as the planner places them.
    pub skills: Vec<SkillPlacement>,
    /// Model steps per skill.
    #[serde(default = "default_steps")]
    pub steps: usize,
}

fn default_steps() -> usize {
    8
}

/// How [`random_reachable`] draws targets.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomTargets {
    /// Targets to make.
    pub count: usize,
    /// Skills per target.
    pub skills: usize,
    /// Least CD + EMD of a target from the start (the settled block's tracked
    /// particles): nearer draws are redrawn, so that no target is reached by
    /// doing nothing (a skill that misses the clay leaves the block as it was).
    pub min_start: f64,
    /// Draws at most this many targets in all before giving up.
    pub max_draws: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// The distribution of each skill: by default the random data's.
    pub sampler: ReshapeSampler,
}

impl Default for RandomTargets {
    fn default() -> Self {
        Self { count: 8, skills: 2, min_start: 0.015, max_draws: 200, seed: 0, sampler: ReshapeSampler::default() }
    }
}

/// One target of [`random_reachable`].
#[derive(Debug, Clone, PartialEq)]
pub struct RandomTarget {
    /// The skills that make it, as a script entry for [`reachable`].
    pub target: ReachableTarget,
    /// Its tracked particles.
    pub points: Vec<[f32; 3]>,
    /// CD + EMD from the start (the settled block's tracked particles).
    pub from_start: f64,
}

/// Reachable targets of `setup`'s hand made from skills drawn at random
/// (`config.sampler`'s distribution, the random data's by default; each skill
/// placed relative to the clay as observed then, as the planner places it),
/// named `{prefix}_{i}`. Draws whose hand cannot be placed, or whose clay ends
/// within `min_start` of the start, are redrawn. The same seed gives the same
/// targets; their scripts regenerate them with [`reachable`].
pub fn random_reachable(setup: &ReshapingSetup, prefix: &str, config: &RandomTargets) -> Result<Vec<RandomTarget>> {
    if config.skills == 0 || !(config.min_start.is_finite() && config.min_start >= 0.0) {
        return Err(PlanError::Config(format!(
            "random targets need at least one skill and a finite, non-negative min_start: {config:?}"
        )));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.seed);
    // Every draw starts from the same settled block, settled once.
    let start_scene = setup.start_scene()?;
    let start = start_scene.object_particles();
    let block = setup.config().block_size;
    let mut out = Vec::with_capacity(config.count);
    for draws in 0.. {
        if out.len() == config.count {
            break;
        }
        if draws == config.max_draws {
            return Err(PlanError::Infeasible(format!(
                "{prefix}: {} of {} targets after {draws} draws: the others could not be placed or ended within {} of the start",
                out.len(),
                config.count,
                config.min_start
            )));
        }
        let skills = (0..config.skills)
            .map(|_| config.sampler.placement(block, &mut rng))
            .collect::<std::result::Result<_, _>>()?;
        let target = ReachableTarget {
            name: format!("{prefix}_{}", out.len()),
            hand: prefix.to_string(),
            urdf: None,
            hand_spec: None,
            skills,
            steps: config.sampler.steps,
        };
        let points = match reachable(&mut start_scene.clone(), &target) {
            Ok(points) => points,
            Err(PlanError::Infeasible(_)) => continue,
            Err(e) => return Err(e),
        };
        let from_start = Distances::between(&points, &start)?.total;
        if from_start >= config.min_start {
            out.push(RandomTarget { target, points, from_start });
        }
    }
    Ok(out)
}

/// Carries out `target`'s skills in `scene`; returns the tracked object particles at the end.
pub fn reachable(scene: &mut ReshapingScene<'_>, target: &ReachableTarget) -> Result<Vec<[f32; 3]>> {
    for (k, placement) in target.skills.iter().enumerate() {
        let observed = scene.object_particles();
        let plan = place_skill(scene.setup(), &Obstacle::Cloud(&observed), placement, target.steps)?;
        if scene.execute_skill::<PlanError>(&plan, &mut |_, _| Ok(()))?.is_none() {
            return Err(PlanError::Infeasible(format!(
                "target {}: skill {k} ({:?}) cannot place the hand over the clay",
                target.name, placement.skill
            )));
        }
    }
    Ok(scene.object_particles())
}

/// The target cloud of `path` (PLY) with `n` points: farthest-point sampled
/// where the file has more, refused where it has fewer (EMD pairs the target
/// with the object particle for particle).
pub fn read_target(path: &std::path::Path, n: usize) -> Result<Vec<[f32; 3]>> {
    let cloud = dexwm_data::read_ply(path)?;
    if cloud.points.len() < n {
        return Err(PlanError::Input(format!(
            "{}: the target has {} points; the object has {n} particles (EMD needs equal sizes)",
            path.display(),
            cloud.points.len()
        )));
    }
    if cloud.points.len() == n {
        return Ok(cloud.points);
    }
    Ok(dexwm_data::farthest_point_sampling(&cloud.points, n, 0).into_iter().map(|i| cloud.points[i]).collect())
}
