//! Streaming, crash-safe writer of dexwm datasets.

use crate::episode::{EpisodeInfo, StepRecord, as_flat};
use crate::error::{DataError, Result, check_values};
use crate::format::{self, EpisodeSpan, proto};
use mcap::records::{MessageHeader, Metadata};
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

struct Channels {
    hand: u16,
    object: u16,
    q: u16,
    u: u16,
    particle_action: u16,
    object_pose: u16,
}

struct OpenEpisode {
    index: usize,
    info: EpisodeInfo,
    span: EpisodeSpan,
    has_pose: bool,
}

/// Writes episodes to one `.mcap` file, one step at a time.
///
/// Each finished episode is flushed as whole chunks followed by its
/// `dexwm.episode` record, so a run killed at any point leaves a file whose
/// completed episodes read back ([`crate::DatasetReader`] recovers files with
/// no summary). Call [`DatasetWriter::finish`] to write the index and learn of
/// any error; dropping an unfinished writer finishes it on a best-effort basis.
pub struct DatasetWriter {
    path: PathBuf,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    channels: Channels,
    episodes: usize,
    next_time_ns: u64,
    open: Option<OpenEpisode>,
    attachments: BTreeSet<String>,
}

/// What [`DatasetWriter::finish`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FinishReport {
    /// Complete episodes in the file.
    pub episodes: usize,
    /// Steps of an episode still open at `finish`; they stay in the file but
    /// belong to no episode, so readers skip them.
    pub discarded_steps: usize,
}

impl DatasetWriter {
    /// Creates (or truncates) `path`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|e| DataError::io(&path, e))?;
        let m = |e| DataError::mcap(&path, e);
        let mut mcap = mcap::WriteOptions::new()
            .profile(format::PROFILE)
            .library(concat!("dexwm-data ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(m)?;
        let mut channel = |topic: &str, schema: format::SchemaSpec| -> Result<u16> {
            let id = mcap.add_schema(&schema.name, &schema.encoding, &schema.data).map_err(m)?;
            mcap.add_channel(id, topic, "protobuf", &BTreeMap::new()).map_err(m)
        };
        let channels = Channels {
            hand: channel(format::TOPIC_HAND, format::point_cloud_schema())?,
            object: channel(format::TOPIC_OBJECT, format::point_cloud_schema())?,
            q: channel(format::TOPIC_Q, format::dexwm_schema("JointState"))?,
            u: channel(format::TOPIC_U, format::dexwm_schema("JointAction"))?,
            particle_action: channel(format::TOPIC_PARTICLE_ACTION, format::dexwm_schema("ParticleAction"))?,
            object_pose: channel(format::TOPIC_OBJECT_POSE, format::pose_schema())?,
        };
        let dataset = Metadata {
            name: format::META_DATASET.into(),
            metadata: BTreeMap::from([
                ("format_version".into(), format::FORMAT_VERSION.to_string()),
                ("writer".into(), concat!("dexwm-data ", env!("CARGO_PKG_VERSION")).into()),
            ]),
        };
        mcap.write_metadata(&dataset).map_err(m)?;
        mcap.flush().map_err(m)?;
        Ok(Self {
            path,
            mcap: Some(mcap),
            channels,
            episodes: 0,
            next_time_ns: 0,
            open: None,
            attachments: BTreeSet::new(),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Complete episodes written so far.
    pub fn episodes(&self) -> usize {
        self.episodes
    }

    fn mcap(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        self.mcap
            .as_mut()
            .ok_or_else(|| DataError::Usage { path: self.path.clone(), reason: "writer already finished".into() })
    }

    /// Stores a file (a URDF, a hand spec, a config) as an MCAP attachment.
    /// An attachment of the same name is stored once; later calls are no-ops.
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<()> {
        if self.attachments.contains(name) {
            return Ok(());
        }
        let path = self.path.clone();
        let attachment = mcap::Attachment {
            log_time: self.next_time_ns,
            create_time: self.next_time_ns,
            name: name.into(),
            media_type: media_type.into(),
            data: data.into(),
        };
        let mcap = self.mcap()?;
        mcap.attach(&attachment).map_err(|e| DataError::mcap(&path, e))?;
        self.attachments.insert(name.into());
        Ok(())
    }

    /// Attaches a hand's URDF and hand spec as `hands/<hand>/hand.urdf` and
    /// `hands/<hand>/hand.toml`, once per hand.
    pub fn attach_hand(&mut self, hand: &str, urdf: &str, spec_toml: &str) -> Result<()> {
        self.attach(&format!("hands/{hand}/hand.urdf"), "application/xml", urdf.as_bytes())?;
        self.attach(&format!("hands/{hand}/hand.toml"), "application/toml", spec_toml.as_bytes())
    }

    /// Starts an episode; returns its index in the file.
    pub fn begin_episode(&mut self, info: EpisodeInfo) -> Result<usize> {
        if let Some(open) = &self.open {
            return Err(DataError::Usage {
                path: self.path.clone(),
                reason: format!("begin_episode while episode {} is still open", open.index),
            });
        }
        if !(info.step_dt.is_finite() && info.step_dt > 0.0) {
            return Err(DataError::Usage {
                path: self.path.clone(),
                reason: format!("episode step_dt must be a positive number of seconds, got {}", info.step_dt),
            });
        }
        let index = self.episodes;
        let span = EpisodeSpan { start_ns: self.next_time_ns, step_ns: format::step_ns(info.step_dt), steps: 0 };
        self.open = Some(OpenEpisode { index, info, span, has_pose: false });
        Ok(index)
    }

    /// Appends one step to the open episode. Counts and finiteness are
    /// checked against the episode header before anything is written.
    pub fn write_step(&mut self, step: &StepRecord<'_>) -> Result<()> {
        let path = self.path.clone();
        let Some(open) = &self.open else {
            return Err(DataError::Usage { path, reason: "write_step outside an episode".into() });
        };
        let (episode, t, info) = (open.index, open.span.steps, &open.info);
        let ctx = || format!("{}: episode {episode} step {t}", path.display());
        check_values(ctx, "hand particles", as_flat(step.hand), info.n_hand * 3)?;
        check_values(ctx, "object particles", as_flat(step.object), info.n_object * 3)?;
        check_values(ctx, "q", step.q, info.dof())?;
        check_values(ctx, "u", step.u, info.dof())?;
        check_values(ctx, "particle action", as_flat(step.particle_action), info.n_hand * 3)?;
        if let Some(pose) = &step.object_pose {
            check_values(ctx, "object pose", pose, 7)?;
        }
        if t > 0 && step.object_pose.is_some() != open.has_pose {
            return Err(DataError::Usage {
                path,
                reason: format!("episode {episode} step {t}: an object pose must be given at every step or at none"),
            });
        }

        let time = open.span.time_of(t);
        let (e, s) = (episode as u32, t as u32);
        let messages: [(u16, Vec<u8>); 5] = [
            (self.channels.hand, prost::Message::encode_to_vec(&format::encode_point_cloud(step.hand, time))),
            (self.channels.object, prost::Message::encode_to_vec(&format::encode_point_cloud(step.object, time))),
            (
                self.channels.q,
                prost::Message::encode_to_vec(&proto::JointState { episode: e, step: s, position: step.q.to_vec() }),
            ),
            (
                self.channels.u,
                prost::Message::encode_to_vec(&proto::JointAction { episode: e, step: s, delta: step.u.to_vec() }),
            ),
            (
                self.channels.particle_action,
                prost::Message::encode_to_vec(&proto::ParticleAction {
                    episode: e,
                    step: s,
                    displacement: as_flat(step.particle_action).to_vec(),
                }),
            ),
        ];
        let pose = step.object_pose.map(|p| prost::Message::encode_to_vec(&format::encode_pose(&p, time)));
        let pose_channel = self.channels.object_pose;
        let mcap = self.mcap()?;
        for (channel_id, data) in messages.iter().map(|(c, d)| (*c, d)).chain(pose.as_ref().map(|d| (pose_channel, d)))
        {
            let header = MessageHeader { channel_id, sequence: s, log_time: time, publish_time: time };
            mcap.write_to_known_channel(&header, data).map_err(|e| DataError::mcap(&path, e))?;
        }
        if let Some(open) = &mut self.open {
            open.span.steps += 1;
            open.has_pose = step.object_pose.is_some();
        }
        Ok(())
    }

    /// Writes a whole episode read from another file (for copying, merging and resuming).
    pub fn write_episode(&mut self, episode: &crate::Episode) -> Result<usize> {
        self.begin_episode(episode.info.clone())?;
        for t in 0..episode.steps() {
            let pose = episode.object_pose.as_ref().map(|p| {
                let mut a = [0.0f32; 7];
                a.copy_from_slice(p.step(t));
                a
            });
            self.write_step(&StepRecord {
                hand: crate::as_points(episode.hand.step(t)),
                object: crate::as_points(episode.object.step(t)),
                q: episode.q.step(t),
                u: episode.u.step(t),
                particle_action: crate::as_points(episode.particle_action.step(t)),
                object_pose: pose,
            })?;
        }
        self.end_episode()
    }

    /// Closes the open episode: writes its header record and flushes, after
    /// which the episode survives a crash. Returns its index.
    pub fn end_episode(&mut self) -> Result<usize> {
        let path = self.path.clone();
        let Some(open) = self.open.take() else {
            return Err(DataError::Usage { path, reason: "end_episode with no open episode".into() });
        };
        let record = Metadata {
            name: format::META_EPISODE.into(),
            metadata: format::episode_metadata(open.index, &open.info, &open.span),
        };
        let mcap = self.mcap()?;
        mcap.write_metadata(&record).map_err(|e| DataError::mcap(&path, e))?;
        mcap.flush().map_err(|e| DataError::mcap(&path, e))?;
        // Leave one empty step between episodes so their time ranges never touch.
        self.next_time_ns = open.span.time_of(open.span.steps + 1);
        self.episodes += 1;
        Ok(open.index)
    }

    /// Writes the summary and index and closes the file.
    pub fn finish(mut self) -> Result<FinishReport> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<FinishReport> {
        let discarded_steps = self.open.take().map_or(0, |o| o.span.steps);
        if let Some(mut mcap) = self.mcap.take() {
            mcap.finish().map_err(|e| DataError::mcap(&self.path, e))?;
        }
        Ok(FinishReport { episodes: self.episodes, discarded_steps })
    }
}

impl Drop for DatasetWriter {
    fn drop(&mut self) {
        if self.mcap.is_some()
            && let Err(e) = self.finish_inner()
        {
            // Drop cannot return the error; say it rather than lose it.
            eprintln!("dexwm-data: finishing {} on drop failed: {e}", self.path.display());
        }
    }
}
