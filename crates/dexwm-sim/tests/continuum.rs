//! The MPM against continuum mechanics, not against itself: a column of clay
//! on the glued table under its own weight, where bar theory gives the answer.
//! With Poisson's ratio 0 the column is in uniaxial stress (no lateral
//! coupling), Young's modulus is 2μ and longitudinal waves travel at
//! c = √(E/ρ); the table holds the bottom (a fixed-free bar of length H).
#![allow(clippy::unwrap_used)]

use dexwm_sim::mpm::{Clay, Material, Mpm, Solver};
use rand::SeedableRng;

mod common;
use common::Nothing;

/// Height and width of the column (unit-cube lengths: 16 and 8 cells of the default grid).
const H: f64 = 0.25;
const W: f64 = 0.125;

fn column(solver: &Solver, material: &Material) -> Clay {
    let floor = solver.bound as f64 * solver.dx();
    let (lo, hi) = (0.5 - W / 2.0, 0.5 + W / 2.0);
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    Clay::block([lo, lo, floor], [hi, hi, floor + H], solver, material, 2, &mut rng)
}

fn centroid_z(clay: &Clay) -> f64 {
    clay.x.iter().map(|x| x.z as f64).sum::<f64>() / clay.len() as f64
}

/// Gravity switched on at once: the column shortens about its static
/// shortening and rings at its fundamental period. Static: the strain at
/// height z is ρg(H − z)/E, so the centroid sinks by ρgH²/(3E). Dynamic: a
/// fixed-free bar's fundamental period is 4H/c.
#[test]
fn an_elastic_column_sinks_by_its_self_weight_shortening_and_rings_at_the_bar_period() {
    let solver = Solver::default();
    let material = Material { youngs_modulus: 100.0, poisson_ratio: 0.0, yield_stress: f64::INFINITY, density: 1.0 };
    let (e, rho, g) = (material.youngs_modulus, material.density, solver.gravity);
    let static_sink = rho * g * H * H / (3.0 * e);
    let period = 4.0 * H / (e / rho).sqrt();
    let substeps_per_period = (period / solver.dt).round() as usize;

    let mut clay = column(&solver, &material);
    let mut mpm = Mpm::new(solver.clone(), material).unwrap();
    let z0 = centroid_z(&clay);
    let nothing: [Nothing; 0] = [];
    let periods = 3;
    let sink: Vec<f64> = (0..periods * substeps_per_period)
        .map(|_| {
            mpm.substep(&mut clay, &nothing);
            z0 - centroid_z(&clay)
        })
        .collect();
    let mean = sink.iter().sum::<f64>() / sink.len() as f64;
    // Periods between successive upward crossings of the mean sinking.
    let crossings: Vec<usize> = (1..sink.len()).filter(|&i| sink[i - 1] < mean && sink[i] >= mean).collect();
    let measured: Vec<f64> = crossings.windows(2).map(|w| (w[1] - w[0]) as f64 * solver.dt).collect();
    let deepest = sink.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "sink: mean {mean:.5}, deepest {deepest:.5} (static {static_sink:.5}); periods {measured:.4?} (bar theory {period:.4})"
    );
    assert!((mean - static_sink).abs() < 0.1 * static_sink, "mean sink {mean:.5}, bar theory {static_sink:.5}");
    // A load applied at once overshoots: the deepest sink is about twice the static one.
    assert!(deepest > 1.6 * static_sink && deepest < 2.2 * static_sink, "deepest {deepest:.5}");
    assert!(!measured.is_empty(), "the column must ring: crossings at {crossings:?}");
    for t in &measured {
        assert!((t - period).abs() < 0.05 * period, "period {t:.4}, bar theory {period:.4}");
    }
}

/// The permanent sink of a short column after its weight is put on slowly and
/// taken off again, with the von Mises yield stress set so that the base of
/// the column yields at `factor` times the stress its weight puts there.
fn permanent_sink(factor: f64) -> (f64, f64) {
    let solver = Solver::default();
    let (h, w) = (H / 2.0, W / 2.0);
    let (e, rho, g) = (100.0, 1.0, solver.gravity);
    // Uniaxial stress with Poisson's ratio 0 strains only the axis: the
    // deviatoric log strain's norm is √(2/3)|ε|, which the return mapping caps
    // at σ_y/(2μ) = σ_y/E, so the column yields at a stress of √(3/2) σ_y.
    let base_stress = rho * g * h;
    let yield_stress = factor * base_stress / 1.5f64.sqrt();
    let material = Material { youngs_modulus: e, poisson_ratio: 0.0, yield_stress, density: rho };
    let floor = solver.bound as f64 * solver.dx();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let (lo, hi) = (0.5 - w / 2.0, 0.5 + w / 2.0);
    let mut clay = Clay::block([lo, lo, floor], [hi, hi, floor + h], &solver, &material, 2, &mut rng);
    let mut mpm = Mpm::new(Solver { gravity: 0.0, ..solver.clone() }, material).unwrap();
    let z0 = centroid_z(&clay);
    let period = ((4.0 * h / (e / rho).sqrt()) / solver.dt).round() as usize;
    let nothing: [Nothing; 0] = [];
    // Up over three periods, held one, down over three: slow next to the column's ringing.
    let ramp = 3 * period;
    let schedule = (0..ramp).map(|i| i as f64 / ramp as f64).chain(std::iter::repeat_n(1.0, period));
    let schedule =
        schedule.chain((0..ramp).map(|i| 1.0 - i as f64 / ramp as f64)).chain(std::iter::repeat_n(0.0, period));
    let mut settled = Vec::new();
    for (i, load) in schedule.enumerate() {
        mpm.solver.gravity = load * g;
        mpm.substep(&mut clay, &nothing);
        if i >= 2 * ramp + period {
            settled.push(z0 - centroid_z(&clay));
        }
    }
    let static_sink = rho * g * h * h / (3.0 * e);
    (settled.iter().sum::<f64>() / settled.len() as f64, static_sink)
}

/// Below the yield stress the column springs back; above it, it keeps a set.
#[test]
fn a_column_keeps_a_permanent_set_only_where_its_weight_exceeds_the_von_mises_yield() {
    let (elastic, static_sink) = permanent_sink(1.25);
    let (plastic, _) = permanent_sink(0.8);
    eprintln!(
        "permanent sink: yield at 1.25x the base stress {elastic:.6}, at 0.8x {plastic:.6} (elastic sink under load {static_sink:.5})"
    );
    assert!(elastic.abs() < 0.1 * static_sink, "a column below yield springs back: {elastic:.6}");
    assert!(plastic > 0.3 * static_sink, "a column above yield keeps a set: {plastic:.6}");
}
