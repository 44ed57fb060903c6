//! The kinematic tree of a URDF: links, joints in parent-before-child order,
//! mimic couplings, and forward kinematics over it.

use crate::error::{KinError, Result};
use crate::geometry::Shape;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

/// How a joint moves its child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rigid.
    Fixed,
    /// Rotation about the axis, within limits.
    Revolute,
    /// Rotation about the axis, unlimited.
    Continuous,
    /// Translation along the axis, within limits.
    Prismatic,
}

/// A joint driven by another: `value = multiplier * source + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// Index of the source joint in [`KinematicModel::joints`].
    pub source: usize,
    /// Multiplier.
    pub multiplier: f64,
    /// Offset.
    pub offset: f64,
}

/// One joint of the tree.
#[derive(Debug, Clone)]
pub struct Joint {
    /// Name in the URDF.
    pub name: String,
    /// Kind of motion.
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Pose of the child frame in the parent frame at value 0.
    pub origin: Isometry3<f64>,
    /// Unit axis in the child frame (unused for fixed joints).
    pub axis: Unit<Vector3<f64>>,
    /// Lower limit (−∞ if none).
    pub lower: f64,
    /// Upper limit (+∞ if none).
    pub upper: f64,
    /// Coupling to another joint, if this joint mimics one.
    pub mimic: Option<Mimic>,
}

impl Joint {
    /// Whether the joint has its own coordinate (moves, and mimics nothing).
    pub fn is_independent(&self) -> bool {
        self.kind != JointKind::Fixed && self.mimic.is_none()
    }

    /// `value` clamped to the limits.
    pub fn clamp(&self, value: f64) -> f64 {
        value.clamp(self.lower, self.upper)
    }

    /// The joint's motion at `value`.
    #[inline]
    pub fn motion(&self, value: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Fixed => Isometry3::identity(),
            JointKind::Revolute | JointKind::Continuous => {
                Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&self.axis, value))
            }
            JointKind::Prismatic => {
                Isometry3::from_parts(Translation3::from(self.axis.into_inner() * value), UnitQuaternion::identity())
            }
        }
    }
}

/// One link: its name, the joint above it and its geometry.
#[derive(Debug, Clone)]
pub struct Link {
    /// Name in the URDF.
    pub name: String,
    /// Index of the joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// Collision geometry (visual where a link has none), in the link frame.
    pub shapes: Vec<Shape>,
}

/// A URDF as a kinematic tree.
#[derive(Debug, Clone)]
pub struct KinematicModel {
    /// Robot name from the URDF.
    pub name: String,
    /// Where it was read from.
    pub source: PathBuf,
    links: Vec<Link>,
    /// Joints, parents before children.
    joints: Vec<Joint>,
    root: usize,
    independent: Vec<usize>,
    /// What was repaired in the URDF text to read it ([`crate::urdf_text`]).
    warnings: Vec<String>,
}

/// Which URDF geometry becomes a link's shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GeometrySource {
    /// `<collision>`, or `<visual>` for links without collision geometry.
    #[default]
    CollisionFirst,
    /// `<visual>` only (the detailed meshes, for comparing shapes).
    Visual,
}

/// How a URDF's geometry is read: which elements, and where mesh files are looked up.
#[derive(Debug, Clone, Default)]
pub struct MeshResolver {
    /// Folders that contain ROS packages, for `package://PKG/...` URIs.
    pub package_paths: Vec<PathBuf>,
    /// Which geometry to read.
    pub source: GeometrySource,
}

impl MeshResolver {
    /// Resolves a URDF `filename` against the URDF's folder and the package paths.
    pub fn resolve(&self, filename: &str, urdf_dir: &Path) -> Option<PathBuf> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (package, rel) = rest.split_once('/').unwrap_or((rest, ""));
            let mut candidates: Vec<PathBuf> = Vec::new();
            for dir in &self.package_paths {
                candidates.push(dir.join(package).join(rel));
                candidates.push(dir.join(rel));
            }
            // Without a search path, a package is usually the URDF's folder or an ancestor of it.
            for dir in urdf_dir.ancestors() {
                if dir.file_name().is_some_and(|n| n == package) {
                    candidates.push(dir.join(rel));
                }
                candidates.push(dir.join(package).join(rel));
            }
            candidates.push(urdf_dir.join(rel));
            return candidates.into_iter().find(|p| p.is_file());
        }
        let path = match filename.strip_prefix("file://") {
            Some(abs) => PathBuf::from(abs),
            None => urdf_dir.join(filename),
        };
        Some(path)
    }
}

fn vec3(v: &urdf_rs::Vec3) -> Vector3<f64> {
    Vector3::new(v.0[0], v.0[1], v.0[2])
}

/// A URDF pose (xyz, rpy with fixed-axis X-Y-Z convention) as an isometry.
pub fn pose_from_urdf(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [r, pi, y] = p.rpy.0;
    Isometry3::from_parts(Translation3::from(vec3(&p.xyz)), UnitQuaternion::from_euler_angles(r, pi, y))
}

impl KinematicModel {
    /// What was repaired in the URDF text to read it (a `<limit>` without
    /// `velocity`, a second `<material>`, an undefined `world` link…), one line each.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Reads a URDF file; meshes are resolved relative to its folder and `resolver`.
    pub fn from_urdf_file(path: impl AsRef<Path>, resolver: &MeshResolver) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| KinError::Io { path: path.to_path_buf(), source: e })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_urdf_str(&text, path, dir, resolver)
    }

    /// Parses URDF text; `path` names it in errors, `mesh_dir` anchors relative mesh paths.
    pub fn from_urdf_str(text: &str, path: &Path, mesh_dir: &Path, resolver: &MeshResolver) -> Result<Self> {
        let (text, warnings) = crate::urdf_text::normalise(text);
        let robot = urdf_rs::read_from_string(&text)
            .map_err(|e| KinError::UrdfSyntax { path: path.to_path_buf(), reason: e.to_string() })?;
        let mut model = Self::from_robot(&robot, path, mesh_dir, resolver)?;
        model.warnings = warnings;
        Ok(model)
    }

    fn from_robot(robot: &urdf_rs::Robot, path: &Path, mesh_dir: &Path, resolver: &MeshResolver) -> Result<Self> {
        let err = |element: String, reason: String| KinError::Urdf { path: path.to_path_buf(), element, reason };
        if robot.links.is_empty() {
            return Err(err(format!("robot {:?}", robot.name), "has no links".into()));
        }
        let mut link_index = std::collections::HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(err(format!("link {:?}", l.name), "is defined twice".into()));
            }
        }
        let mut joint_names = std::collections::HashSet::new();
        let mut parent_of: Vec<Option<usize>> = vec![None; robot.links.len()];
        for (j, joint) in robot.joints.iter().enumerate() {
            let element = format!("joint {:?}", joint.name);
            if !joint_names.insert(joint.name.as_str()) {
                return Err(err(element, "is defined twice".into()));
            }
            let Some(&p) = link_index.get(joint.parent.link.as_str()) else {
                return Err(err(element, format!("parent link {:?} does not exist", joint.parent.link)));
            };
            let Some(&c) = link_index.get(joint.child.link.as_str()) else {
                return Err(err(element, format!("child link {:?} does not exist", joint.child.link)));
            };
            if let Some(other) = parent_of[c] {
                return Err(err(
                    element,
                    format!("link {:?} is already the child of joint {:?}", joint.child.link, robot.joints[other].name),
                ));
            }
            if p == c {
                return Err(err(element, "is its own parent (a cycle)".into()));
            }
            parent_of[c] = Some(j);
        }
        let roots: Vec<usize> = (0..robot.links.len()).filter(|&l| parent_of[l].is_none()).collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => {
                return Err(err(format!("robot {:?}", robot.name), "has no root link: the joints form a cycle".into()));
            }
            many => {
                let names: Vec<_> = many.iter().map(|&l| robot.links[l].name.as_str()).collect();
                return Err(err(
                    format!("robot {:?}", robot.name),
                    format!("has several root links (not one tree): {names:?}"),
                ));
            }
        };
        // Parent-before-child order by a walk from the root; unreached links are a cycle.
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        for (j, joint) in robot.joints.iter().enumerate() {
            children[link_index[joint.parent.link.as_str()]].push(j);
        }
        let mut order = Vec::with_capacity(robot.joints.len());
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            for &j in children[l].iter().rev() {
                order.push(j);
                stack.push(link_index[robot.joints[j].child.link.as_str()]);
            }
        }
        if order.len() != robot.joints.len() {
            let reached: std::collections::HashSet<usize> = order.iter().copied().collect();
            let stray = (0..robot.joints.len()).find(|j| !reached.contains(j)).unwrap_or(0);
            return Err(err(
                format!("joint {:?}", robot.joints[stray].name),
                "is part of a cycle, unreachable from the root".into(),
            ));
        }
        let position: std::collections::HashMap<usize, usize> =
            order.iter().enumerate().map(|(k, &j)| (j, k)).collect();

        let mut joints = Vec::with_capacity(order.len());
        for &j in &order {
            let u = &robot.joints[j];
            let element = format!("joint {:?}", u.name);
            let kind = match u.joint_type {
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(err(
                        element,
                        format!(
                            "joint type {other:?} is not supported inside a hand (use the hand spec's mount for a floating base)"
                        ),
                    ));
                }
            };
            let origin_values = u.origin.xyz.0.iter().chain(&u.origin.rpy.0);
            if origin_values.clone().any(|v| !v.is_finite()) {
                return Err(err(element, "origin has a non-finite value".into()));
            }
            let raw_axis = vec3(&u.axis.xyz);
            let axis = if kind == JointKind::Fixed {
                Unit::new_normalize(Vector3::x())
            } else if !(raw_axis.iter().all(|v| v.is_finite()) && raw_axis.norm() > 1e-9) {
                return Err(err(element, format!("axis {:?} is zero or not finite", u.axis.xyz.0)));
            } else {
                Unit::new_normalize(raw_axis)
            };
            let (lower, upper) = match kind {
                JointKind::Revolute | JointKind::Prismatic => {
                    let (lo, hi) = (u.limit.lower, u.limit.upper);
                    if lo.is_nan() || hi.is_nan() {
                        return Err(err(element, format!("limit is NaN (lower {lo}, upper {hi})")));
                    }
                    if lo > hi {
                        return Err(err(element, format!("lower limit {lo} is above upper limit {hi}")));
                    }
                    (lo, hi)
                }
                JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                JointKind::Fixed => (0.0, 0.0),
            };
            joints.push(Joint {
                name: u.name.clone(),
                kind,
                parent: link_index[u.parent.link.as_str()],
                child: link_index[u.child.link.as_str()],
                origin: pose_from_urdf(&u.origin),
                axis,
                lower,
                upper,
                mimic: None,
            });
        }
        // Mimic couplings, by name, then resolved through chains of mimics.
        for (k, &j) in order.iter().enumerate() {
            let Some(m) = &robot.joints[j].mimic else { continue };
            let element = format!("joint {:?}", robot.joints[j].name);
            let Some(src) = robot.joints.iter().position(|o| o.name == m.joint) else {
                return Err(err(element, format!("mimics joint {:?}, which does not exist", m.joint)));
            };
            let (multiplier, offset) = (m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0));
            if !(multiplier.is_finite() && offset.is_finite()) {
                return Err(err(element, "mimic multiplier or offset is not finite".into()));
            }
            if joints[k].kind == JointKind::Fixed {
                continue;
            }
            joints[k].mimic = Some(Mimic { source: position[&src], multiplier, offset });
        }
        for k in 0..joints.len() {
            let mut seen = 0;
            while let Some(m) = joints[k].mimic {
                let Some(next) = joints[m.source].mimic else { break };
                seen += 1;
                if seen > joints.len() {
                    return Err(err(format!("joint {:?}", joints[k].name), "mimic couplings form a cycle".into()));
                }
                joints[k].mimic = Some(Mimic {
                    source: next.source,
                    multiplier: m.multiplier * next.multiplier,
                    offset: m.multiplier * next.offset + m.offset,
                });
            }
            if let Some(m) = joints[k].mimic
                && joints[m.source].kind == JointKind::Fixed
            {
                return Err(err(
                    format!("joint {:?}", joints[k].name),
                    format!("mimics fixed joint {:?}", joints[m.source].name),
                ));
            }
        }

        let mut links: Vec<Link> =
            robot.links.iter().map(|l| Link { name: l.name.clone(), parent_joint: None, shapes: Vec::new() }).collect();
        for (k, j) in joints.iter().enumerate() {
            links[j.child].parent_joint = Some(k);
        }
        for (i, l) in robot.links.iter().enumerate() {
            let element = format!("link {:?}", l.name);
            let use_visual = l.collision.is_empty() || resolver.source == GeometrySource::Visual;
            let geometry: Vec<(&urdf_rs::Pose, &urdf_rs::Geometry)> = if use_visual {
                l.visual.iter().map(|v| (&v.origin, &v.geometry)).collect()
            } else {
                l.collision.iter().map(|c| (&c.origin, &c.geometry)).collect()
            };
            for (origin, g) in geometry {
                let shape = crate::geometry::shape_from_urdf(origin, g, path, &element, mesh_dir, resolver)?;
                links[i].shapes.push(shape);
            }
        }
        // Independent joints in URDF file order (the default order of q).
        let mut independent: Vec<usize> = (0..joints.len()).filter(|&k| joints[k].is_independent()).collect();
        independent.sort_by_key(|&k| order[k]);
        Ok(Self {
            name: robot.name.clone(),
            source: path.to_path_buf(),
            links,
            joints,
            root,
            independent,
            warnings: Vec::new(),
        })
    }

    /// Links, in URDF order.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// Joints, parents before children.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Index of the root link.
    pub fn root(&self) -> usize {
        self.root
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Index of a joint by name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The joints with their own coordinate (not fixed, not mimic), in URDF file order.
    pub fn independent_joints(&self) -> &[usize] {
        &self.independent
    }

    /// Expands independent joint values (one per [`Self::independent_joints`],
    /// used as given) into a value per joint, mimics included, clamped to limits.
    pub fn joint_values(&self, independent: &[f64], out: &mut [f64]) {
        for v in out.iter_mut() {
            *v = 0.0;
        }
        for (&k, &v) in self.independent.iter().zip(independent) {
            out[k] = self.joints[k].clamp(v);
        }
        for (k, j) in self.joints.iter().enumerate() {
            if let Some(m) = j.mimic {
                out[k] = j.clamp(m.multiplier * out[m.source] + m.offset);
            }
        }
    }

    /// World pose of every link for per-joint `values` (from [`Self::joint_values`])
    /// with the root at `base`. `out` has one entry per link.
    #[inline]
    pub fn link_poses(&self, base: &Isometry3<f64>, values: &[f64], out: &mut [Isometry3<f64>]) {
        out[self.root] = *base;
        for (j, &v) in self.joints.iter().zip(values) {
            out[j.child] = out[j.parent] * j.origin * j.motion(v);
        }
    }
}
