//! The on-disk layout of a dexwm dataset: topics, schemas, the metadata
//! records and how particle clouds are packed. Reader and writer both go
//! through here so the two cannot drift apart.

use crate::episode::{Domain, EpisodeInfo, Task};
use bytes::Bytes;
use foxglove::Encode;
use foxglove::messages::{
    PackedElementField, PointCloud, Pose, Quaternion, Timestamp, Vector3, packed_element_field::NumericType,
};
use std::collections::BTreeMap;

/// Version of the layout described here, stored in the `dexwm.dataset` record.
pub const FORMAT_VERSION: u32 = 1;
/// MCAP profile string of dexwm files.
pub const PROFILE: &str = "dexwm";
/// Frame every particle cloud is expressed in.
pub const WORLD_FRAME: &str = "world";

/// Hand particles, `foxglove.PointCloud`.
pub const TOPIC_HAND: &str = "/hand/particles";
/// Object particles, `foxglove.PointCloud`.
pub const TOPIC_OBJECT: &str = "/object/particles";
/// Joint state q, `dexwm.JointState`.
pub const TOPIC_Q: &str = "/hand/joint_state";
/// Joint action u, `dexwm.JointAction`.
pub const TOPIC_U: &str = "/hand/joint_action";
/// Particle action, `dexwm.ParticleAction`.
pub const TOPIC_PARTICLE_ACTION: &str = "/hand/particle_action";
/// Pose of a rigid object, `foxglove.PoseInFrame` (optional: pushing only).
pub const TOPIC_OBJECT_POSE: &str = "/object/pose";

/// Name of the per-file metadata record.
pub const META_DATASET: &str = "dexwm.dataset";
/// Name of the per-episode metadata record, written when the episode ends:
/// its presence marks the episode complete.
pub const META_EPISODE: &str = "dexwm.episode";

/// prost types generated from `proto/dexwm.proto`.
#[allow(missing_docs)]
pub mod proto {
    include!(concat!(env!("OUT_DIR"), "/dexwm.rs"));
}

/// The `FileDescriptorSet` of `proto/dexwm.proto`: the schema data of every
/// dexwm-owned channel.
pub const DEXWM_DESCRIPTOR: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/dexwm_descriptor.bin"));

/// A schema as MCAP stores it.
pub struct SchemaSpec {
    /// Schema name, e.g. `foxglove.PointCloud`.
    pub name: String,
    /// Schema encoding (`protobuf`).
    pub encoding: String,
    /// Schema data (a binary FileDescriptorSet).
    pub data: Vec<u8>,
}

/// The schema of the Foxglove point cloud channels.
pub fn point_cloud_schema() -> SchemaSpec {
    let schema = PointCloud::get_schema();
    // The foxglove crate always provides this well-known schema.
    let schema = schema.unwrap_or_else(|| foxglove::Schema::new("foxglove.PointCloud", "protobuf", Vec::new()));
    SchemaSpec { name: schema.name, encoding: schema.encoding, data: schema.data.into_owned() }
}

/// The schema of a dexwm-owned message, by its protobuf name.
pub fn dexwm_schema(message: &str) -> SchemaSpec {
    SchemaSpec { name: format!("dexwm.{message}"), encoding: "protobuf".into(), data: DEXWM_DESCRIPTOR.to_vec() }
}

/// The schema of the object pose channel.
pub fn pose_schema() -> SchemaSpec {
    let schema = foxglove::messages::PoseInFrame::get_schema()
        .unwrap_or_else(|| foxglove::Schema::new("foxglove.PoseInFrame", "protobuf", Vec::new()));
    SchemaSpec { name: schema.name, encoding: schema.encoding, data: schema.data.into_owned() }
}

/// `[x, y, z, qx, qy, qz, qw]` as a `foxglove.PoseInFrame` in the world frame.
pub fn encode_pose(pose: &[f32; 7], log_time_ns: u64) -> foxglove::messages::PoseInFrame {
    let p = pose.map(f64::from);
    foxglove::messages::PoseInFrame {
        timestamp: Some(timestamp(log_time_ns)),
        frame_id: WORLD_FRAME.into(),
        pose: Some(Pose {
            position: Some(Vector3 { x: p[0], y: p[1], z: p[2] }),
            orientation: Some(Quaternion { x: p[3], y: p[4], z: p[5], w: p[6] }),
        }),
    }
}

/// The `[x, y, z, qx, qy, qz, qw]` of a decoded pose.
pub fn decode_pose(m: &foxglove::messages::PoseInFrame) -> Result<[f32; 7], String> {
    let pose = m.pose.as_ref().ok_or("pose is missing")?;
    let (p, q) = (
        pose.position.as_ref().ok_or("position is missing")?,
        pose.orientation.as_ref().ok_or("orientation is missing")?,
    );
    Ok([p.x, p.y, p.z, q.x, q.y, q.z, q.w].map(|v| v as f32))
}

/// Packs points as a `foxglove.PointCloud` with float32 x/y/z at offsets
/// 0/4/8, an identity pose and the world frame.
pub fn encode_point_cloud(points: &[[f32; 3]], log_time_ns: u64) -> PointCloud {
    let mut data = Vec::with_capacity(points.len() * 12);
    for p in points {
        for c in p {
            data.extend_from_slice(&c.to_le_bytes());
        }
    }
    let field =
        |name: &str, offset: u32| PackedElementField { name: name.into(), offset, r#type: NumericType::Float32 as i32 };
    PointCloud {
        timestamp: Some(timestamp(log_time_ns)),
        frame_id: WORLD_FRAME.into(),
        pose: Some(Pose {
            position: Some(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
            orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
        }),
        point_stride: 12,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        data: Bytes::from(data),
    }
}

/// Reads x/y/z of a decoded point cloud into `out` (flat, 3 per point).
/// Accepts any stride and field order, as long as x, y and z are float32.
pub fn decode_point_cloud(cloud: &PointCloud, out: &mut Vec<f32>) -> Result<(), String> {
    let stride = cloud.point_stride as usize;
    let mut offsets = [usize::MAX; 3];
    for f in &cloud.fields {
        let axis = match f.name.as_str() {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => continue,
        };
        if f.r#type != NumericType::Float32 as i32 {
            return Err(format!("field {} is not float32 (type {})", f.name, f.r#type));
        }
        offsets[axis] = f.offset as usize;
    }
    if let Some(axis) = offsets.iter().position(|&o| o == usize::MAX) {
        return Err(format!("no field {}", ["x", "y", "z"][axis]));
    }
    if stride == 0 || offsets.iter().any(|&o| o + 4 > stride) {
        return Err(format!("point_stride {stride} does not hold fields at {offsets:?}"));
    }
    if !cloud.data.len().is_multiple_of(stride) {
        return Err(format!("data length {} is not a multiple of point_stride {stride}", cloud.data.len()));
    }
    out.clear();
    for point in cloud.data.chunks_exact(stride) {
        for &o in &offsets {
            out.push(f32::from_le_bytes([point[o], point[o + 1], point[o + 2], point[o + 3]]));
        }
    }
    Ok(())
}

fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

/// Where an episode's messages lie on the file's log-time axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpisodeSpan {
    /// Log time of step 0, nanoseconds.
    pub start_ns: u64,
    /// Nanoseconds between steps (at least 1).
    pub step_ns: u64,
    /// Number of steps.
    pub steps: usize,
}

impl EpisodeSpan {
    /// Log time of step `t`.
    pub fn time_of(&self, t: usize) -> u64 {
        self.start_ns + self.step_ns * t as u64
    }

    /// Log time of the last step (the start for an empty episode).
    pub fn end_ns(&self) -> u64 {
        self.time_of(self.steps.saturating_sub(1))
    }
}

/// Converts step duration in seconds to whole nanoseconds for the log-time axis.
pub fn step_ns(step_dt: f64) -> u64 {
    ((step_dt * 1e9).round() as u64).max(1)
}

/// Writes the episode header as the string map of an MCAP metadata record.
pub fn episode_metadata(index: usize, info: &EpisodeInfo, span: &EpisodeSpan) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("episode".into(), index.to_string());
    m.insert("hand".into(), info.hand.clone());
    m.insert("task".into(), info.task.to_string());
    m.insert("domain".into(), info.domain.to_string());
    m.insert("joint_names".into(), serde_json::Value::from(info.joint_names.clone()).to_string());
    m.insert("n_hand_particles".into(), info.n_hand.to_string());
    m.insert("n_object_particles".into(), info.n_object.to_string());
    m.insert("object_correspondence".into(), info.object_correspondence.to_string());
    m.insert("step_dt".into(), format!("{:?}", info.step_dt));
    m.insert("seed".into(), info.seed.to_string());
    m.insert("params".into(), info.params.to_string());
    m.insert("steps".into(), span.steps.to_string());
    m.insert("start_time_ns".into(), span.start_ns.to_string());
    m.insert("step_time_ns".into(), span.step_ns.to_string());
    m
}

/// Parses an episode metadata record; the error names the bad key.
pub fn parse_episode_metadata(m: &BTreeMap<String, String>) -> Result<(usize, EpisodeInfo, EpisodeSpan), String> {
    fn get<'a>(m: &'a BTreeMap<String, String>, key: &str) -> Result<&'a str, String> {
        m.get(key).map(String::as_str).ok_or_else(|| format!("episode record has no key {key:?}"))
    }
    fn parse<T: std::str::FromStr>(m: &BTreeMap<String, String>, key: &str) -> Result<T, String>
    where
        T::Err: std::fmt::Display,
    {
        let s = get(m, key)?;
        s.parse().map_err(|e| format!("episode record key {key:?} = {s:?}: {e}"))
    }
    let joint_names: Vec<String> =
        serde_json::from_str(get(m, "joint_names")?).map_err(|e| format!("episode record key \"joint_names\": {e}"))?;
    let params = serde_json::from_str(get(m, "params")?).map_err(|e| format!("episode record key \"params\": {e}"))?;
    let info = EpisodeInfo {
        hand: get(m, "hand")?.to_string(),
        task: parse::<Task>(m, "task")?,
        domain: parse::<Domain>(m, "domain")?,
        joint_names,
        n_hand: parse(m, "n_hand_particles")?,
        n_object: parse(m, "n_object_particles")?,
        object_correspondence: parse(m, "object_correspondence")?,
        step_dt: parse(m, "step_dt")?,
        seed: parse(m, "seed")?,
        params,
    };
    let span = EpisodeSpan {
        start_ns: parse(m, "start_time_ns")?,
        step_ns: parse(m, "step_time_ns")?,
        steps: parse(m, "steps")?,
    };
    if span.step_ns == 0 {
        return Err("episode record key \"step_time_ns\" is 0".into());
    }
    Ok((parse(m, "episode")?, info, span))
}
