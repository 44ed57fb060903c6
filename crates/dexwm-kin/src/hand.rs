//! A hand: kinematic model + spec, with q laid out as the mount coordinates
//! followed by the actuated joints, and forward kinematics Φ(q).

use crate::error::{KinError, Result};
use crate::model::{KinematicModel, MeshResolver};
use crate::particles::ParticleSet;
use crate::spec::{HandSpec, MountAxis};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// A hand ready for kinematics: `q = [mount coordinates..., actuated joints...]`.
#[derive(Debug, Clone)]
pub struct Hand {
    spec: HandSpec,
    spec_source: PathBuf,
    model: KinematicModel,
    urdf_text: String,
    names: Vec<String>,
    mount_axes: Vec<MountAxis>,
    /// For each actuated finger joint, its position in `model.independent_joints()`.
    actuated: Vec<usize>,
    /// Rest value of every independent joint (clamped), in `independent_joints()` order.
    rest: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    mount_rotation: UnitQuaternion<f64>,
}

/// Reusable buffers of one forward-kinematics evaluation, so hot loops do
/// not allocate. One per thread.
#[derive(Debug, Clone)]
pub struct FkScratch {
    independent: Vec<f64>,
    values: Vec<f64>,
    poses: Vec<Isometry3<f64>>,
}

impl Hand {
    /// Builds a hand from a URDF file and an optional spec file (defaults
    /// otherwise, see [`HandSpec::default_for`]).
    pub fn from_files(urdf: impl AsRef<Path>, spec: Option<&Path>, resolver: &MeshResolver) -> Result<Self> {
        let urdf = urdf.as_ref();
        let text = std::fs::read_to_string(urdf).map_err(|e| KinError::Io { path: urdf.to_path_buf(), source: e })?;
        let model = KinematicModel::from_urdf_str(&text, urdf, urdf.parent().unwrap_or(Path::new(".")), resolver)?;
        let (spec, spec_source) = match spec {
            Some(p) => {
                let s = std::fs::read_to_string(p).map_err(|e| KinError::Io { path: p.to_path_buf(), source: e })?;
                let spec = HandSpec::from_toml(&s, p)?;
                (spec, p.to_path_buf())
            }
            None => {
                (HandSpec::default_for(&model.name), PathBuf::from(format!("<default spec for {}>", urdf.display())))
            }
        };
        Self::new(model, text, spec, spec_source)
    }

    /// Combines a parsed model and spec, checking that they agree.
    pub fn new(model: KinematicModel, urdf_text: String, spec: HandSpec, spec_source: PathBuf) -> Result<Self> {
        let bad = |reason: String| KinError::Spec { path: spec_source.clone(), reason };
        let independent = model.independent_joints();
        let position_of = |name: &str| -> Result<usize> {
            let Some(j) = model.joint_index(name) else {
                return Err(bad(format!("joint {name:?} is not in the URDF")));
            };
            independent
                .iter()
                .position(|&k| k == j)
                .ok_or_else(|| bad(format!("joint {name:?} is fixed or a mimic; it cannot be actuated")))
        };
        let actuated: Vec<usize> = match &spec.actuated {
            Some(names) => names.iter().map(|n| position_of(n)).collect::<Result<_>>()?,
            None => (0..independent.len()).collect(),
        };
        let mut seen = std::collections::HashSet::new();
        if let Some(&dup) = actuated.iter().find(|&&a| !seen.insert(a)) {
            return Err(bad(format!(
                "joint {:?} is listed twice in `actuated`",
                model.joints()[independent[dup]].name
            )));
        }
        for name in spec.rest.keys() {
            position_of(name)?;
        }
        for f in &spec.fingers {
            for j in &f.joints {
                let p = position_of(j)?;
                if !actuated.contains(&p) {
                    return Err(bad(format!("finger {:?}: joint {j:?} is not actuated", f.name)));
                }
            }
            if model.link_index(&f.tip).is_none() {
                return Err(bad(format!("finger {:?}: tip link {:?} is not in the URDF", f.name, f.tip)));
            }
        }
        if let Some(palm) = &spec.palm
            && model.link_index(palm).is_none()
        {
            return Err(bad(format!("palm link {palm:?} is not in the URDF")));
        }
        for link in spec.particles.density.keys() {
            if model.link_index(link).is_none() {
                return Err(bad(format!("particle density names link {link:?}, which is not in the URDF")));
            }
        }
        if spec.mount.xyz.iter().chain(&spec.mount.rpy).any(|v| !v.is_finite()) {
            return Err(bad("mount xyz/rpy must be finite".into()));
        }
        let mut mount_axes = spec.mount.actuated.clone();
        mount_axes.sort();
        mount_axes.dedup();
        let rest: Vec<f64> = independent
            .iter()
            .map(|&k| {
                let j = &model.joints()[k];
                j.clamp(spec.rest.get(&j.name).copied().unwrap_or(0.0))
            })
            .collect();
        let mut names: Vec<String> = mount_axes.iter().map(|a| a.joint_name().to_string()).collect();
        let (mut lower, mut upper) = (vec![f64::NEG_INFINITY; names.len()], vec![f64::INFINITY; names.len()]);
        for &a in &actuated {
            let j = &model.joints()[independent[a]];
            names.push(j.name.clone());
            lower.push(j.lower);
            upper.push(j.upper);
        }
        let [r, p, y] = spec.mount.rpy;
        Ok(Self {
            mount_rotation: UnitQuaternion::from_euler_angles(r, p, y),
            spec,
            spec_source,
            model,
            urdf_text,
            names,
            mount_axes,
            actuated,
            rest,
            lower,
            upper,
        })
    }

    /// Hand name (from the spec).
    pub fn name(&self) -> &str {
        &self.spec.name
    }

    /// The spec.
    pub fn spec(&self) -> &HandSpec {
        &self.spec
    }

    /// Where the spec came from.
    pub fn spec_source(&self) -> &Path {
        &self.spec_source
    }

    /// What was repaired in the URDF text to read it ([`KinematicModel::warnings`]).
    pub fn warnings(&self) -> &[String] {
        self.model.warnings()
    }

    /// The kinematic model.
    pub fn model(&self) -> &KinematicModel {
        &self.model
    }

    /// The URDF text the hand was built from (stored with datasets).
    pub fn urdf_text(&self) -> &str {
        &self.urdf_text
    }

    /// Names of the q coordinates: mount coordinates, then actuated joints.
    pub fn joint_names(&self) -> &[String] {
        &self.names
    }

    /// Length of q.
    pub fn dof(&self) -> usize {
        self.names.len()
    }

    /// Number of leading mount coordinates in q.
    pub fn mount_dof(&self) -> usize {
        self.mount_axes.len()
    }

    /// Lower limits of q (−∞ for mount coordinates and continuous joints).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper limits of q.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Index in q of a coordinate by name.
    pub fn q_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The rest configuration: the mount at its spec pose, joints at rest.
    pub fn rest_q(&self) -> Vec<f64> {
        let mut q: Vec<f64> = self.mount_axes.iter().map(|&a| self.mount_rest(a)).collect();
        q.extend(self.actuated.iter().map(|&a| self.rest[a]));
        q
    }

    fn mount_rest(&self, a: MountAxis) -> f64 {
        match a {
            MountAxis::X => self.spec.mount.xyz[0],
            MountAxis::Y => self.spec.mount.xyz[1],
            MountAxis::Z => self.spec.mount.xyz[2],
            MountAxis::Roll | MountAxis::Pitch | MountAxis::Yaw => 0.0,
        }
    }

    /// Checks that `q` has `dof` finite values (`what` names it in errors).
    pub fn check_q(&self, q: &[f64], what: &str) -> Result<()> {
        if q.len() != self.dof() {
            return Err(KinError::WrongDof {
                hand: self.name().into(),
                what: what.into(),
                expected: self.dof(),
                found: q.len(),
                names: self.names.join(", "),
            });
        }
        if let Some((index, &value)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(KinError::NonFinite {
                hand: self.name().into(),
                what: what.into(),
                index,
                joint: self.names[index].clone(),
                value,
            });
        }
        Ok(())
    }

    /// Like [`Self::check_q`], and refuses values outside the joint limits.
    pub fn check_limits(&self, q: &[f64]) -> Result<()> {
        self.check_q(q, "q")?;
        for (i, &v) in q.iter().enumerate() {
            if v < self.lower[i] || v > self.upper[i] {
                return Err(KinError::OutOfLimits {
                    hand: self.name().into(),
                    joint: self.names[i].clone(),
                    value: v,
                    lower: self.lower[i],
                    upper: self.upper[i],
                });
            }
        }
        Ok(())
    }

    /// `q` clamped into the joint limits.
    pub fn clamp(&self, q: &[f64]) -> Vec<f64> {
        q.iter().zip(self.lower.iter().zip(&self.upper)).map(|(&v, (&lo, &hi))| v.clamp(lo, hi)).collect()
    }

    /// World pose of the URDF root for the mount coordinates in `q`.
    pub fn mount_pose(&self, q: &[f64]) -> Isometry3<f64> {
        let mut c = [self.spec.mount.xyz[0], self.spec.mount.xyz[1], self.spec.mount.xyz[2], 0.0, 0.0, 0.0];
        for (i, &a) in self.mount_axes.iter().enumerate() {
            c[a as usize] = q[i];
        }
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), c[5])
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), c[4])
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), c[3])
            * self.mount_rotation;
        Isometry3::from_parts(Translation3::new(c[0], c[1], c[2]), rotation)
    }

    /// Fresh buffers for [`Self::fk_into`].
    pub fn scratch(&self) -> FkScratch {
        FkScratch {
            independent: self.rest.clone(),
            values: vec![0.0; self.model.joints().len()],
            poses: vec![Isometry3::identity(); self.model.links().len()],
        }
    }

    /// World pose of every link at `q` (clamped into the limits), into the
    /// scratch buffers; returns them. `q` must have been checked.
    #[inline]
    pub fn fk_into<'s>(&self, q: &[f64], scratch: &'s mut FkScratch) -> &'s [Isometry3<f64>] {
        let m = self.mount_dof();
        for (&a, &v) in self.actuated.iter().zip(&q[m..]) {
            scratch.independent[a] = v;
        }
        self.model.joint_values(&scratch.independent, &mut scratch.values);
        self.model.link_poses(&self.mount_pose(q), &scratch.values, &mut scratch.poses);
        &scratch.poses
    }

    /// World pose of every link at `q` (clamped into the limits).
    pub fn link_poses(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>> {
        self.check_q(q, "q")?;
        let mut s = self.scratch();
        Ok(self.fk_into(q, &mut s).to_vec())
    }

    /// Hand particles Φ(q) for `set`. q is clamped into the joint limits.
    pub fn particles(&self, set: &ParticleSet, q: &[f64]) -> Result<Vec<[f32; 3]>> {
        self.check_q(q, "q")?;
        let mut out = vec![[0.0; 3]; set.len()];
        let mut s = self.scratch();
        set.place(self.fk_into(q, &mut s), &mut out);
        Ok(out)
    }

    /// Particle action Φ(q + u) − Φ(q): the displacement of every particle.
    /// Both configurations are clamped into the joint limits.
    pub fn particle_action(&self, set: &ParticleSet, q: &[f64], u: &[f64]) -> Result<Vec<[f32; 3]>> {
        self.check_q(q, "q")?;
        self.check_q(u, "u")?;
        let next: Vec<f64> = q.iter().zip(u).map(|(a, b)| a + b).collect();
        self.check_q(&next, "q + u")?;
        let mut s = self.scratch();
        let before = set.place_f64(self.fk_into(q, &mut s));
        let after = set.place_f64(self.fk_into(&next, &mut s));
        Ok(before
            .iter()
            .zip(&after)
            .map(|(b, a)| [(a[0] - b[0]) as f32, (a[1] - b[1]) as f32, (a[2] - b[2]) as f32])
            .collect())
    }

    /// Φ for a batch: `qs` holds `B` configurations back to back (`B × dof`),
    /// `out` receives `B × set.len()` particles. Parallel over configurations;
    /// each result equals [`Self::particles`] of its row bit for bit.
    pub fn particles_batch(&self, set: &ParticleSet, qs: &[f64], out: &mut [[f32; 3]]) -> Result<()> {
        let dof = self.dof();
        if dof == 0 || !qs.len().is_multiple_of(dof) {
            return Err(KinError::WrongDof {
                hand: self.name().into(),
                what: "batch".into(),
                expected: dof,
                found: qs.len(),
                names: format!("a batch must hold a multiple of {dof} values"),
            });
        }
        let b = qs.len() / dof;
        if out.len() != b * set.len() {
            return Err(KinError::Particles {
                hand: self.name().into(),
                reason: format!("output holds {} particles, the batch needs {}", out.len(), b * set.len()),
            });
        }
        for (row, q) in qs.chunks_exact(dof).enumerate() {
            self.check_q(q, &format!("batch row {row}"))?;
        }
        if set.is_empty() {
            return Ok(());
        }
        // Chunks of rows per task keep the scratch reuse high and the split even.
        let rows_per_task = b.div_ceil(rayon::current_num_threads() * 4).max(1);
        qs.par_chunks(rows_per_task * dof).zip(out.par_chunks_mut(rows_per_task * set.len())).for_each_init(
            || self.scratch(),
            |s, (qs, out)| {
                for (q, o) in qs.chunks_exact(dof).zip(out.chunks_exact_mut(set.len())) {
                    set.place(self.fk_into(q, s), o);
                }
            },
        );
        Ok(())
    }
}
