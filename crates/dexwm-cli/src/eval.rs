//! `dexwm eval`: the paper's prediction metrics of a world model on a dataset.

use crate::error::CliError;
use dexwm_data::DatasetReader;
use dexwm_graph::{DpiNet, Precision};
use dexwm_kin::Skill;
use std::collections::BTreeMap;
use std::path::Path;

/// Per-hand sums of the metrics at one horizon.
#[derive(Debug, Default, Clone, Copy)]
struct Sums {
    mse: f64,
    cd: f64,
    emd: f64,
    n: usize,
}

impl Sums {
    fn add(&mut self, pred: &[[f32; 3]], truth: &[[f32; 3]], correspondence: bool) -> Result<(), CliError> {
        let plan_err = |e: dexwm_plan::PlanError| CliError::Usage(e.to_string());
        let mse = if correspondence {
            pred.iter()
                .zip(truth)
                .map(|(p, t)| (0..3).map(|k| ((p[k] - t[k]) as f64).powi(2)).sum::<f64>())
                .sum::<f64>()
                / (3 * pred.len()) as f64
        } else {
            f64::NAN
        };
        self.mse += mse;
        self.cd += dexwm_plan::chamfer(pred, truth).map_err(plan_err)? as f64;
        self.emd += dexwm_plan::emd(pred, truth, None).map_err(plan_err)?.0 as f64;
        self.n += 1;
        Ok(())
    }

    fn json(&self) -> serde_json::Value {
        let n = self.n.max(1) as f64;
        serde_json::json!({"mse": self.mse / n, "cd": self.cd / n, "emd": self.emd / n, "samples": self.n})
    }
}

/// The skill a reshaping episode's header records (`params.episode.skill`); none for other episodes.
fn episode_skill(params: &serde_json::Value) -> Option<&str> {
    params.get("episode")?.get("skill")?.as_str()
}

/// Evaluates `model` on every episode of `data` (with `skill`, on the episodes
/// of that skill only): one-step prediction from each recorded state, and
/// `horizon`-step rollouts from every `horizon`-th state; with `motion_gate`,
/// every predicted step holds the object particles no hand particle is near
/// ([`dexwm_graph::gate`]), as the planner's gated predictions do.
pub fn eval(
    model: &Path,
    data: &Path,
    horizon: usize,
    json: bool,
    precision: Precision,
    skill: Option<Skill>,
    motion_gate: Option<f32>,
) -> Result<(), CliError> {
    let mut net = DpiNet::load(model).map_err(|e| CliError::Usage(e.to_string()))?;
    net.set_precision(precision).map_err(|e| CliError::Usage(e.to_string()))?;
    if let Some(g) = motion_gate {
        dexwm_graph::gate::check_gate(g).map_err(|e| CliError::Usage(format!("--motion-gate: {e}")))?;
    }
    let gate = dexwm_graph::gate::hook(motion_gate);
    let (mut ws, mut out) = (dexwm_graph::Workspace::default(), Vec::new());
    let r = DatasetReader::open(data)?;
    // Per hand: the model one-step and over the horizon, then doing nothing (the
    // object stays where it is) over the same windows, the baseline to beat.
    let mut per_hand: BTreeMap<String, [Sums; 4]> = BTreeMap::new();
    let mut seen = std::collections::BTreeSet::new();
    for entry in r.episodes() {
        // The header says the skill: episodes of other skills are not read.
        if let Some(skill) = skill {
            let this = episode_skill(&entry.info.params);
            seen.insert(this.unwrap_or("none recorded"));
            if this != Some(skill.name()) {
                continue;
            }
        }
        let e = r.episode(entry.index)?;
        let corr = e.info.object_correspondence;
        let steps = e.steps();
        let sums = per_hand.entry(e.info.hand.clone()).or_default();
        let state = |t: usize| (e.object.points(t).unwrap_or_default(), e.hand.points(t).unwrap_or_default());
        let action = |t: usize| -> Vec<[f32; 3]> {
            let (h0, h1) = (e.hand.points(t).unwrap_or_default(), e.hand.points(t + 1).unwrap_or_default());
            h0.iter().zip(h1).map(|(a, b)| [b[0] - a[0], b[1] - a[1], b[2] - a[2]]).collect()
        };
        for t in 0..steps.saturating_sub(1) {
            let (obj, hand) = state(t);
            let mut next = net.step(obj, hand, &action(t)).map_err(|e| CliError::Usage(e.to_string()))?;
            gate(obj, hand, &mut next);
            sums[0].add(&next, state(t + 1).0, corr)?;
            sums[2].add(obj, state(t + 1).0, corr)?;
        }
        let mut t = 0;
        while t + horizon < steps {
            let (obj, hand) = state(t);
            let actions: Vec<[f32; 3]> = (t..t + horizon).flat_map(action).collect();
            out.resize(horizon * obj.len(), [0.0; 3]);
            net.rollout_in_with(obj, hand, &actions, horizon, None, &mut ws, &mut out, gate)
                .map_err(|e| CliError::Usage(e.to_string()))?;
            let last = &out[(horizon - 1) * obj.len()..];
            sums[1].add(last, state(t + horizon).0, corr)?;
            sums[3].add(obj, state(t + horizon).0, corr)?;
            t += horizon;
        }
    }
    if per_hand.is_empty() {
        return Err(CliError::Usage(match skill {
            Some(skill) if !seen.is_empty() => format!(
                "{}: no episodes of skill {} to evaluate on (the file's skills: {})",
                data.display(),
                skill.name(),
                seen.into_iter().collect::<Vec<_>>().join(", ")
            ),
            _ => format!("{}: no episodes to evaluate on", data.display()),
        }));
    }
    if json {
        let doc: serde_json::Map<String, serde_json::Value> = per_hand
            .iter()
            .map(|(h, [one, roll, still_one, still_roll])| {
                let doc = serde_json::json!({
                    "one_step": one.json(),
                    format!("{horizon}_step"): roll.json(),
                    "do_nothing": {"one_step": still_one.json(), format!("{horizon}_step"): still_roll.json()},
                });
                (h.clone(), doc)
            })
            .collect();
        println!("{:#}", serde_json::Value::Object(doc));
        return Ok(());
    }
    let only = skill.map(|s| format!(" ({} episodes only)", s.name())).unwrap_or_default();
    let gated = motion_gate.map(|g| format!(", clay beyond {g} m of the hand held")).unwrap_or_default();
    println!("{}: prediction error on {}{only}{gated}", model.display(), data.display());
    println!(
        "{:<18} {:>9} {:>11} {:>11} {:>11}   {:>11} {:>11} {:>11}",
        "hand", "horizon", "MSE (m²)", "CD (m)", "EMD (m)", "still: MSE", "CD", "EMD"
    );
    for (hand, [one, roll, still_one, still_roll]) in &per_hand {
        for (label, s, still) in [("1", one, still_one), (&*horizon.to_string(), roll, still_roll)] {
            let (n, m) = (s.n.max(1) as f64, still.n.max(1) as f64);
            println!(
                "{hand:<18} {label:>9} {:>11.3e} {:>11.3e} {:>11.3e}   {:>11.3e} {:>11.3e} {:>11.3e}",
                s.mse / n,
                s.cd / n,
                s.emd / n,
                still.mse / m,
                still.cd / m,
                still.emd / m
            );
        }
    }
    println!("(still: doing nothing, the object where it is, over the same windows)");
    Ok(())
}
