//! The summary of a closed-loop run (`summary.json` of `dexwm plan`, the dict
//! of `dexwm_py.plan_reshaping`): one definition, so that every front end
//! reports the same run the same way.

use crate::closed_loop::{
    Carried, ClosedLoopConfig, ClosedLoopReport, DenseScore, Distances, Dynamics, Ending, Plant, UpdateRecord,
};
use crate::error::{PlanError, Result};
use dexwm_data::Task;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What a run was, beside what it did.
#[derive(Debug, Clone, Copy)]
pub struct RunInfo<'a> {
    /// The hand's name.
    pub hand: &'a str,
    /// The world model's files (several: an ensemble); none: the embedded
    /// default (or the simulator).
    pub model: &'a [PathBuf],
    /// What the planner predicted with (its name and member count go in the summary).
    pub dynamics: Dynamics<'a>,
    /// The target's file, where it came from one.
    pub target: Option<&'a Path>,
    /// Wall-clock seconds of the whole run.
    pub seconds: f64,
    /// Worker threads the planner ran on.
    pub threads: usize,
}

/// The summary of one run.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary<'r, Pl, Ex, Po> {
    /// The task.
    pub task: Task,
    /// The target's file.
    pub target: Option<&'r Path>,
    /// Where the target puts the object (box pose; clay centroid and extent).
    pub target_pose: Po,
    /// The hand.
    pub hand: &'r str,
    /// The model's file (an ensemble's joined by `" + "`), or `"embedded default"`.
    pub model: String,
    /// Models the planner predicted with: 1, more for an ensemble, 0 with the simulator.
    pub members: usize,
    /// `"model"` or `"simulator"`.
    pub dynamics: &'static str,
    /// What the models' dense layers computed in: `"f32"` or `"bf16"` (absent with the simulator).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub precision: Option<dexwm_graph::Precision>,
    /// Distances to the target at the start.
    pub start: Distances,
    /// Distances to the target at the end.
    pub end: Distances,
    /// The start and end scored with more particles ([`RunSummary::with_dense`]), where the front end has a dense target.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dense: Option<DenseScore>,
    /// Chamfer distance at the end (m).
    pub cd: f64,
    /// EMD at the end (m).
    pub emd: f64,
    /// Where the object was at the start.
    pub start_pose: Po,
    /// Where it was at the end.
    pub end_pose: Po,
    /// Whether the end is below the threshold.
    pub success: bool,
    /// The success threshold on CD + EMD (m).
    pub success_threshold: f64,
    /// Skills carried out (one episode each in the trajectory; skipped ones not counted).
    pub skills: usize,
    /// Model steps carried out.
    pub steps: usize,
    /// Whether a stop request ended the run.
    pub stopped: bool,
    /// Why the run ended.
    pub ending: Ending,
    /// Wall-clock seconds of the run.
    pub seconds: f64,
    /// Wall-clock seconds of each planning update.
    pub seconds_per_update: Vec<f64>,
    /// Worker threads.
    pub threads: usize,
    /// The closed-loop configuration.
    pub config: &'r ClosedLoopConfig,
    /// The task's search space (from `config`).
    pub space: serde_json::Value,
    /// Every planning update.
    pub updates: &'r [UpdateRecord<Pl, Ex, Po>],
}

impl<'r, Pl, Ex: Carried, Po: Copy> RunSummary<'r, Pl, Ex, Po> {
    /// The summary of `report`, a run of plant `P` toward `target` with `config`.
    pub fn of<P>(
        plant: &P,
        report: &'r ClosedLoopReport<Pl, Ex, Po>,
        target: &[[f32; 3]],
        config: &'r ClosedLoopConfig,
        info: &RunInfo<'r>,
    ) -> Result<Self>
    where
        P: Plant<Executed = Ex, Pose = Po>,
    {
        let space = serde_json::to_value(P::space(&config.planner)).map_err(|e| PlanError::Input(e.to_string()))?;
        Ok(Self {
            task: P::TASK,
            target: info.target,
            target_pose: plant.pose(target)?,
            hand: info.hand,
            model: match (info.dynamics, info.model) {
                (Dynamics::Simulator, _) => "none (the simulator predicts)".into(),
                (_, []) => "embedded default".into(),
                (_, paths) => paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" + "),
            },
            members: info.dynamics.members(),
            dynamics: info.dynamics.name(),
            precision: info.dynamics.precision(),
            start: report.start,
            end: report.end,
            dense: None,
            cd: report.end.cd,
            emd: report.end.emd,
            start_pose: report.poses[0],
            end_pose: report.poses[1],
            success: report.success,
            success_threshold: config.success_threshold,
            skills: report.skills(),
            steps: report.steps,
            stopped: report.stopped,
            ending: report.ending,
            seconds: info.seconds,
            seconds_per_update: report.updates.iter().map(|u| u.plan.seconds).collect(),
            threads: info.threads,
            config,
            space,
            updates: &report.updates,
        })
    }

    /// With the run scored at more particles too (`start` and `end`: the
    /// object's whole cloud before and after the run, [`Plant::dense_object`]).
    pub fn with_dense(mut self, start: &[[f32; 3]], end: &[[f32; 3]], target: &[[f32; 3]]) -> Result<Self> {
        self.dense = Some(DenseScore::between(start, end, target)?);
        Ok(self)
    }

    /// One line for a terminal: the distances, skills, time and why the run ended.
    pub fn line(&self) -> String {
        let what = match self.task {
            Task::Reshaping => "skills",
            Task::Pushing => "pushes",
        };
        let ending = match self.ending {
            Ending::Success => "success".to_string(),
            Ending::Budget => format!("not reached within the budget of {what}"),
            Ending::NoImprovement => match self.updates.last().and_then(|u| u.margin) {
                Some(margin) => format!(
                    "not reached: none of the {what} was predicted to improve on doing nothing by more than {margin:.4} \
                     (the acceptance margin: min_improvement or the model's largest error so far, over the share of \
                     predicted gains the run realised)"
                ),
                None => format!(
                    "not reached: the {what} carried out realised none of their predicted gain, so no prediction is trusted"
                ),
            },
            Ending::Stopped => "stopped".to_string(),
        };
        let dense = self.dense.map_or(String::new(), |d| {
            format!(" (at {} particles {:.4} -> {:.4})", d.points, d.start.total, d.end.total)
        });
        format!(
            "CD+EMD {:.4} -> {:.4} (CD {:.4}, EMD {:.4}){dense} in {} {what}, {:.0} s; {ending}",
            self.start.total, self.end.total, self.end.cd, self.end.emd, self.skills, self.seconds
        )
    }
}
