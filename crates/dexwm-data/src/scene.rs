//! One-frame (or few-frame) scenes for looking at in Foxglove: point clouds
//! plus a TF tree, outside the dataset format (no episodes).

use crate::error::{DataError, Result};
use crate::format;
use foxglove::Encode;
use foxglove::messages::{FrameTransform, FrameTransforms, Quaternion, Vector3};
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// A rigid transform placing `child` in `parent`: translation (m) and unit quaternion (x, y, z, w).
#[derive(Debug, Clone, PartialEq)]
pub struct Transform {
    /// Parent frame.
    pub parent: String,
    /// Child frame.
    pub child: String,
    /// Translation of the child origin in the parent frame.
    pub translation: [f64; 3],
    /// Rotation of the child frame, as (x, y, z, w).
    pub rotation: [f64; 4],
}

/// Writes a scene: each cloud as `foxglove.PointCloud` on its topic (frame
/// `world`) and the transforms as one `foxglove.FrameTransforms` on `/tf`.
pub fn write_scene(path: impl AsRef<Path>, clouds: &[(&str, &[[f32; 3]])], transforms: &[Transform]) -> Result<()> {
    let path = path.as_ref();
    let m = |e| DataError::mcap(path, e);
    let file = File::create(path).map_err(|e| DataError::io(path, e))?;
    let mut w = mcap::WriteOptions::new().profile(format::PROFILE).create(BufWriter::new(file)).map_err(m)?;
    let cloud_schema = format::point_cloud_schema();
    let schema = w.add_schema(&cloud_schema.name, &cloud_schema.encoding, &cloud_schema.data).map_err(m)?;
    for (topic, points) in clouds {
        let channel = w.add_channel(schema, topic, "protobuf", &BTreeMap::new()).map_err(m)?;
        let data = prost::Message::encode_to_vec(&format::encode_point_cloud(points, 0));
        w.write_to_known_channel(
            &MessageHeader { channel_id: channel, sequence: 0, log_time: 0, publish_time: 0 },
            &data,
        )
        .map_err(m)?;
    }
    if !transforms.is_empty() {
        let tf_schema =
            FrameTransforms::get_schema().ok_or_else(|| DataError::format(path, "no FrameTransforms schema"))?;
        let schema = w.add_schema(&tf_schema.name, &tf_schema.encoding, &tf_schema.data).map_err(m)?;
        let channel = w.add_channel(schema, "/tf", "protobuf", &BTreeMap::new()).map_err(m)?;
        let message = FrameTransforms {
            transforms: transforms
                .iter()
                .map(|t| FrameTransform {
                    timestamp: None,
                    parent_frame_id: t.parent.clone(),
                    child_frame_id: t.child.clone(),
                    translation: Some(Vector3 { x: t.translation[0], y: t.translation[1], z: t.translation[2] }),
                    rotation: Some(Quaternion {
                        x: t.rotation[0],
                        y: t.rotation[1],
                        z: t.rotation[2],
                        w: t.rotation[3],
                    }),
                })
                .collect(),
        };
        let data = prost::Message::encode_to_vec(&message);
        w.write_to_known_channel(
            &MessageHeader { channel_id: channel, sequence: 0, log_time: 0, publish_time: 0 },
            &data,
        )
        .map_err(m)?;
    }
    w.finish().map_err(m)?;
    Ok(())
}
