//! `dexwm hands` and `dexwm hand show`, and the `--hand/--urdf/--hand-spec`
//! options every hand-taking command shares.

use crate::error::CliError;
use dexwm_data::{Cloud, PlyEncoding, Transform, write_ply, write_scene};
use dexwm_kin::Skill;
use dexwm_kin::{BUILTIN_HANDS, Hand, MeshResolver, ParticleSet, builtin_hand};
use rand::{RngExt, SeedableRng};
use std::path::PathBuf;

/// Which hand: a built-in by name, or a URDF with an optional spec.
#[derive(Debug, Clone, clap::Args)]
pub struct HandArgs {
    /// Built-in hand: ability, allegro, xhand, leap, shadow, shadow-noforearm, human.
    #[arg(long, conflicts_with = "urdf")]
    pub hand: Option<String>,
    /// Any hand's URDF (meshes relative to it or under --package-path).
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// Hand spec (TOML) for --urdf; without it every independent joint is actuated.
    #[arg(long, requires = "urdf")]
    pub hand_spec: Option<PathBuf>,
    /// Folder holding ROS packages, for package:// mesh paths (repeatable).
    #[arg(long)]
    pub package_path: Vec<PathBuf>,
}

impl HandArgs {
    /// Loads the hand, defaulting to `default` when neither option is given.
    pub fn load(&self, default: &str) -> Result<Hand, CliError> {
        match (&self.hand, &self.urdf) {
            (_, Some(urdf)) => {
                let resolver = MeshResolver { package_paths: self.package_path.clone(), ..Default::default() };
                let hand = Hand::from_files(urdf, self.hand_spec.as_deref(), &resolver)?;
                for warning in hand.warnings() {
                    eprintln!("dexwm: warning: {}: {warning}", urdf.display());
                }
                Ok(hand)
            }
            (Some(name), None) => Ok(builtin_hand(name)?),
            (None, None) => Ok(builtin_hand(default)?),
        }
    }
}

pub fn list(json: bool) -> Result<(), CliError> {
    let mut rows = Vec::new();
    for name in BUILTIN_HANDS {
        let hand = builtin_hand(name)?;
        let joints: Vec<_> = (0..hand.dof())
            .map(|i| serde_json::json!({"name": hand.joint_names()[i], "lower": finite(hand.lower()[i]), "upper": finite(hand.upper()[i])}))
            .collect();
        rows.push(serde_json::json!({
            "name": name,
            "description": hand.spec().description,
            "dof": hand.dof() - hand.mount_dof(),
            "mount_dof": hand.mount_dof(),
            "links": hand.model().links().len(),
            "particles": {"reshaping": hand.spec().particles.reshaping, "pushing": hand.spec().particles.pushing},
            "joints": joints,
        }));
    }
    if json {
        println!("{:#}", serde_json::Value::from(rows));
        return Ok(());
    }
    println!(
        "{:<17} {:>4} {:>6} {:>6}  {:>9} {:>7}  description",
        "hand", "dof", "mount", "links", "reshaping", "pushing"
    );
    for r in &rows {
        let text = |v: &serde_json::Value| v.as_str().map_or_else(|| v.to_string(), str::to_string);
        println!(
            "{:<17} {:>4} {:>6} {:>6}  {:>9} {:>7}  {}",
            text(&r["name"]),
            text(&r["dof"]),
            text(&r["mount_dof"]),
            text(&r["links"]),
            text(&r["particles"]["reshaping"]),
            text(&r["particles"]["pushing"]),
            text(&r["description"])
        );
    }
    println!();
    for r in &rows {
        let joints: Vec<String> = r["joints"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|j| match (j["lower"].as_f64(), j["upper"].as_f64()) {
                (Some(lo), Some(hi)) => format!("{} [{lo:.3}, {hi:.3}]", j["name"].as_str().unwrap_or_default()),
                _ => j["name"].as_str().unwrap_or_default().to_string(),
            })
            .collect();
        println!("{}: {}", r["name"].as_str().unwrap_or_default(), joints.join(", "));
    }
    Ok(())
}

fn finite(v: f64) -> serde_json::Value {
    if v.is_finite() { v.into() } else { serde_json::Value::Null }
}

/// Options of `dexwm hand show`.
#[derive(Debug, Clone, clap::Args)]
pub struct ShowArgs {
    #[command(flatten)]
    pub hand: HandArgs,
    /// Joint values by name, e.g. `--q 1=0.5 --q mount_yaw=0.3` (others at rest).
    #[arg(long, value_parser = parse_assignment, conflicts_with = "random")]
    pub q: Vec<(String, f64)>,
    /// A random in-limit configuration instead (mount at rest).
    #[arg(long)]
    pub random: bool,
    /// Seed of --random.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of particles (default: the spec's reshaping count).
    #[arg(long)]
    pub particles: Option<usize>,
    /// Output PLY of the particles (with a `link` property).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a one-frame MCAP scene: the particles plus a FrameTransform per link.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
}

pub fn parse_assignment(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s.split_once('=').ok_or_else(|| format!("expected NAME=VALUE, got {s:?}"))?;
    let v: f64 = value.parse().map_err(|_| format!("{value:?} is not a number"))?;
    Ok((name.to_string(), v))
}

pub fn show(args: &ShowArgs) -> Result<(), CliError> {
    let hand = args.hand.load("leap")?;
    let mut q = hand.rest_q();
    if args.random {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
        let m = hand.mount_dof();
        for ((v, &lo), &hi) in q[m..].iter_mut().zip(&hand.lower()[m..]).zip(&hand.upper()[m..]) {
            *v = if lo.is_finite() && hi.is_finite() { rng.random_range(lo..=hi) } else { rng.random_range(-1.0..1.0) };
        }
    }
    for (name, v) in &args.q {
        let i = hand.q_index(name).ok_or_else(|| {
            CliError::Usage(format!(
                "hand {} has no joint {name:?}; joints: {}",
                hand.name(),
                hand.joint_names().join(", ")
            ))
        })?;
        q[i] = *v;
    }
    hand.check_limits(&q)?;
    let n = args.particles.unwrap_or(hand.spec().particles.reshaping);
    let set = ParticleSet::sample(&hand, n)?;
    let points = hand.particles(&set, &q)?;
    let links = set.links().iter().map(|&l| l as f32).collect();
    write_ply(
        &args.out,
        &Cloud { points: points.clone(), properties: vec![("link".into(), links)] },
        PlyEncoding::BinaryLittleEndian,
    )?;
    eprintln!("wrote {} particles of {} to {}", points.len(), hand.name(), args.out.display());
    if let Some(path) = &args.mcap {
        let poses = hand.link_poses(&q)?;
        let transforms: Vec<Transform> = hand
            .model()
            .links()
            .iter()
            .zip(&poses)
            .map(|(link, pose)| {
                let r = pose.rotation.quaternion().coords;
                Transform {
                    parent: dexwm_data::format::WORLD_FRAME.into(),
                    child: link.name.clone(),
                    translation: pose.translation.vector.into(),
                    rotation: [r[0], r[1], r[2], r[3]],
                }
            })
            .collect();
        write_scene(path, &[(dexwm_data::format::TOPIC_HAND, &points)], &transforms)?;
        eprintln!("wrote the scene ({} link frames) to {}", transforms.len(), path.display());
    }
    let names: Vec<String> = hand.joint_names().iter().zip(&q).map(|(n, v)| format!("{n}={v:.4}")).collect();
    println!("{}", names.join(" "));
    println!("reshaping skills:");
    for skill in Skill::ALL {
        let missing = skill.missing(&hand);
        if missing.is_empty() {
            let groups: Vec<String> = skill
                .fingers()
                .iter()
                .filter_map(|f| hand.spec().finger(*f))
                .map(|g| format!("{} ({}; tip {})", g.name.name(), g.joints.join(", "), g.tip))
                .collect();
            let uses = if groups.is_empty() { "the palm".to_string() } else { groups.join(", ") };
            println!("  {:<14} ready: {uses}", skill.name());
        } else {
            println!("  {:<14} needs {}", skill.name(), missing.join("; "));
        }
    }
    Ok(())
}
