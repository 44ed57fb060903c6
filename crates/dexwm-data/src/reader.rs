//! Random-access reader of dexwm datasets, with recovery of files whose
//! writer never finished.

use crate::episode::{Episode, EpisodeInfo, StepArray};
use crate::error::{DataError, Result};
use crate::format::{self, EpisodeSpan, proto};
use crate::records;
use mcap::records::{Record, op};
use memmap2::Mmap;
use std::collections::HashMap;
use std::fs::File;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// An episode as listed in a file: its header and where its steps lie.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEntry {
    /// Position of the episode in the file.
    pub index: usize,
    /// The episode header.
    pub info: EpisodeInfo,
    /// Its steps on the file's log-time axis.
    pub span: EpisodeSpan,
}

impl EpisodeEntry {
    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.span.steps
    }
}

/// A file stored in a dataset (URDF, hand spec, config).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttachmentData {
    /// Attachment name, e.g. `hands/leap/hand.urdf`.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Contents.
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Topic {
    Hand,
    Object,
    Q,
    U,
    ParticleAction,
    ObjectPose,
}

impl Topic {
    /// Topics every step has.
    const REQUIRED: [Topic; 5] = [Topic::Hand, Topic::Object, Topic::Q, Topic::U, Topic::ParticleAction];
    const ALL: [Topic; 6] = [Topic::Hand, Topic::Object, Topic::Q, Topic::U, Topic::ParticleAction, Topic::ObjectPose];

    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    fn name(self) -> &'static str {
        match self {
            Topic::Hand => format::TOPIC_HAND,
            Topic::Object => format::TOPIC_OBJECT,
            Topic::Q => format::TOPIC_Q,
            Topic::U => format::TOPIC_U,
            Topic::ParticleAction => format::TOPIC_PARTICLE_ACTION,
            Topic::ObjectPose => format::TOPIC_OBJECT_POSE,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct ChunkRef {
    offset: usize,
    length: usize,
    start_ns: u64,
    end_ns: u64,
}

/// Reads a dexwm `.mcap` file: lists episodes and returns any episode, step
/// or range of steps as dense arrays.
///
/// A complete file is read through its summary (chunk and metadata indexes),
/// touching only the chunks of the episode asked for. A file with no summary
/// (its writer was killed) is scanned once at open; every episode whose
/// header record was written reads back, and [`DatasetReader::recovery`]
/// says what was wrong with the file.
pub struct DatasetReader {
    path: PathBuf,
    mmap: Mmap,
    chunks: Vec<ChunkRef>,
    channels: HashMap<u16, Topic>,
    episodes: Vec<EpisodeEntry>,
    attachments: Vec<AttachmentData>,
    recovery: Option<String>,
}

impl DatasetReader {
    /// Opens `path`.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|e| DataError::io(&path, e))?;
        // Safety of the map: dexwm never writes a file it is reading; a file
        // truncated under us by another process is the caller's contract.
        #[allow(unsafe_code)]
        let mmap = unsafe { Mmap::map(&file) }.map_err(|e| DataError::io(&path, e))?;
        if mmap.len() < mcap::MAGIC.len() || mmap[..mcap::MAGIC.len()] != *mcap::MAGIC {
            return Err(DataError::format(&path, "not an MCAP file (bad magic bytes)"));
        }
        let mut reader = Self {
            path,
            mmap,
            chunks: Vec::new(),
            channels: HashMap::new(),
            episodes: Vec::new(),
            attachments: Vec::new(),
            recovery: None,
        };
        // The summary is read by the `mcap` crate, which trusts the lengths inside records:
        // only a file whose every record is sound goes to it; any other is scanned record
        // by record, each checked first, up to the first that is not.
        let why = match records::check_file(&reader.mmap) {
            Ok(()) => None,
            Err(records::FileProblem::Unfinished(_)) => {
                Some("the file has no summary (its writer did not finish)".into())
            }
            Err(records::FileProblem::Unsound(e)) => Some(format!("the file's records are not all readable ({e})")),
        };
        if let Some(why) = why {
            reader.scan(why)?;
            reader.check_episodes()?;
            return Ok(reader);
        }
        match mcap::Summary::read(&reader.mmap) {
            Ok(Some(summary)) => reader.load_summary(&summary)?,
            Ok(None) => reader.scan("the file has no summary (its writer did not finish)".into())?,
            Err(e) => reader.scan(format!("the file has no readable summary (its writer did not finish: {e})"))?,
        }
        reader.check_episodes()?;
        Ok(reader)
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The complete episodes, in file order.
    pub fn episodes(&self) -> &[EpisodeEntry] {
        &self.episodes
    }

    /// The files stored with the dataset.
    pub fn attachments(&self) -> &[AttachmentData] {
        &self.attachments
    }

    /// `Some(reason)` when the file had to be recovered by a linear scan.
    pub fn recovery(&self) -> Option<&str> {
        self.recovery.as_deref()
    }

    /// One episode, all steps.
    pub fn episode(&self, episode: usize) -> Result<Episode> {
        let steps = self.entry(episode)?.steps();
        self.steps(episode, 0..steps)
    }

    /// Steps `range` of one episode (the arrays start at `range.start`).
    pub fn steps(&self, episode: usize, range: Range<usize>) -> Result<Episode> {
        let entry = self.entry(episode)?;
        if range.start > range.end || range.end > entry.steps() {
            return Err(DataError::OutOfRange {
                path: self.path.clone(),
                what: "step",
                index: range.end.max(range.start),
                count: entry.steps(),
            });
        }
        let info = &entry.info;
        let n = range.len();
        // The sizes come from the file's metadata: refuse what cannot be held
        // instead of aborting on the allocation.
        let array = |rows: usize, cols: usize, what: &str| {
            StepArray::try_zeros(n, rows, cols).ok_or_else(|| {
                DataError::format(
                    &self.path,
                    format!("episode {episode}: {n} steps of {rows} × {cols} {what} values do not fit in memory"),
                )
            })
        };
        let mut out = Episode {
            index: episode,
            info: info.clone(),
            hand: array(info.n_hand, 3, "hand particle")?,
            object: array(info.n_object, 3, "object particle")?,
            q: array(1, info.dof(), "joint")?,
            u: array(1, info.dof(), "joint action")?,
            particle_action: array(info.n_hand, 3, "particle action")?,
            object_pose: None,
        };
        if n == 0 {
            return Ok(out);
        }
        let (t0, t1) = (entry.span.time_of(range.start), entry.span.time_of(range.end - 1));
        let mut seen = vec![[false; 6]; n];
        let mut scratch = Vec::new();
        for chunk in self.chunks.iter().filter(|c| c.end_ns >= t0 && c.start_ns <= t1) {
            let body = &self.mmap[chunk.offset + 9..chunk.offset + chunk.length];
            let (header, data) = match mcap::parse_record(op::CHUNK, body).map_err(|e| self.mcap_err(e))? {
                Record::Chunk { header, data } => (header, data),
                _ => return Err(DataError::format(&self.path, "chunk index points at a non-chunk record")),
            };
            let payload = records::chunk_payload(&header, &data).map_err(|e| self.chunk_err(chunk.offset, e))?;
            for record in records::chunk_records(&payload) {
                let Record::Message { header, data } = record.map_err(|e| self.chunk_err(chunk.offset, e))? else {
                    continue;
                };
                if header.log_time < t0 || header.log_time > t1 {
                    continue;
                }
                let Some(&topic) = self.channels.get(&header.channel_id) else {
                    continue;
                };
                let step = header.sequence as usize;
                if !range.contains(&step) || entry.span.time_of(step) != header.log_time {
                    return Err(DataError::format(
                        &self.path,
                        format!(
                            "message on {} at log time {} has sequence {step}, which is not a step of episode {episode}",
                            topic.name(),
                            header.log_time
                        ),
                    ));
                }
                let local = step - range.start;
                self.decode_into(&mut out, topic, episode, step, local, &data, &mut scratch)?;
                seen[local][topic as usize] = true;
            }
        }
        let posed = seen.iter().any(|s| s[Topic::ObjectPose as usize]);
        for (local, seen) in seen.iter().enumerate() {
            let required = Topic::REQUIRED.into_iter().chain(posed.then_some(Topic::ObjectPose));
            if let Some(topic) = required.into_iter().find(|t| !seen[*t as usize]) {
                return Err(DataError::MissingMessage {
                    path: self.path.clone(),
                    episode,
                    step: range.start + local,
                    topic: topic.name(),
                });
            }
        }
        Ok(out)
    }

    #[allow(clippy::too_many_arguments)]
    fn decode_into(
        &self,
        out: &mut Episode,
        topic: Topic,
        episode: usize,
        step: usize,
        local: usize,
        data: &[u8],
        scratch: &mut Vec<f32>,
    ) -> Result<()> {
        let decode_err = |reason: String| DataError::Decode {
            path: self.path.clone(),
            topic: topic.name().into(),
            episode,
            step,
            reason,
        };
        let values: &[f32] = match topic {
            Topic::Hand | Topic::Object => {
                let cloud = <foxglove::messages::PointCloud as prost::Message>::decode(data)
                    .map_err(|e| decode_err(e.to_string()))?;
                format::decode_point_cloud(&cloud, scratch).map_err(decode_err)?;
                scratch
            }
            Topic::ParticleAction => {
                let m =
                    <proto::ParticleAction as prost::Message>::decode(data).map_err(|e| decode_err(e.to_string()))?;
                *scratch = m.displacement;
                scratch
            }
            Topic::Q => {
                let m = <proto::JointState as prost::Message>::decode(data).map_err(|e| decode_err(e.to_string()))?;
                *scratch = m.position;
                scratch
            }
            Topic::U => {
                let m = <proto::JointAction as prost::Message>::decode(data).map_err(|e| decode_err(e.to_string()))?;
                *scratch = m.delta;
                scratch
            }
            Topic::ObjectPose => {
                let m = <foxglove::messages::PoseInFrame as prost::Message>::decode(data)
                    .map_err(|e| decode_err(e.to_string()))?;
                *scratch = format::decode_pose(&m).map_err(decode_err)?.to_vec();
                scratch
            }
        };
        let target = match topic {
            Topic::Hand => &mut out.hand,
            Topic::Object => &mut out.object,
            Topic::Q => &mut out.q,
            Topic::U => &mut out.u,
            Topic::ParticleAction => &mut out.particle_action,
            Topic::ObjectPose => out.object_pose.get_or_insert_with(|| StepArray::zeros(out.hand.steps(), 1, 7)),
        };
        let slot = target.step_mut(local);
        if values.len() != slot.len() {
            return Err(DataError::WrongCount {
                context: format!("{}: episode {episode} step {step} on {}", self.path.display(), topic.name()),
                what: "values",
                expected: slot.len(),
                found: values.len(),
            });
        }
        slot.copy_from_slice(values);
        Ok(())
    }

    fn entry(&self, episode: usize) -> Result<&EpisodeEntry> {
        self.episodes.get(episode).ok_or(DataError::OutOfRange {
            path: self.path.clone(),
            what: "episode",
            index: episode,
            count: self.episodes.len(),
        })
    }

    /// The body of the record an index of the summary points at, once its place, opcode,
    /// length and fields are checked (an index may point anywhere in a corrupt file).
    fn indexed_record(&self, offset: u64, length: u64, opcode: u8, what: &str) -> Result<&[u8]> {
        let bad = |reason: String| DataError::format(&self.path, format!("{what} index at byte {offset}: {reason}"));
        let fits = length >= 9 && offset.checked_add(length).is_some_and(|end| end <= self.mmap.len() as u64);
        if !fits {
            return Err(bad(format!("{length} bytes there do not fit the file's {} bytes", self.mmap.len())));
        }
        let (found, body, record_end) = records::record_at(&self.mmap, offset as usize).map_err(bad)?;
        if found != opcode || record_end as u64 != offset + length {
            return Err(bad(format!("not a {what} record of {length} bytes (opcode {found:#04x})")));
        }
        records::check_record(opcode, body).map_err(bad)?;
        Ok(body)
    }

    fn chunk_err(&self, offset: usize, reason: String) -> DataError {
        DataError::format(&self.path, format!("the chunk at byte {offset}: {reason}"))
    }

    fn mcap_err(&self, e: mcap::McapError) -> DataError {
        DataError::mcap(&self.path, e)
    }

    fn add_channel(&mut self, id: u16, topic: &str) {
        if let Some(t) = Topic::from_name(topic) {
            self.channels.insert(id, t);
        }
    }

    fn add_metadata(&mut self, m: &mcap::records::Metadata) -> Result<()> {
        if m.name != format::META_EPISODE {
            return Ok(());
        }
        let (index, info, span) =
            format::parse_episode_metadata(&m.metadata).map_err(|reason| DataError::format(&self.path, reason))?;
        self.episodes.push(EpisodeEntry { index, info, span });
        Ok(())
    }

    fn load_summary(&mut self, summary: &mcap::Summary) -> Result<()> {
        for (id, channel) in &summary.channels {
            self.add_channel(*id, &channel.topic);
        }
        self.chunks = summary
            .chunk_indexes
            .iter()
            .map(|c| ChunkRef {
                offset: c.chunk_start_offset as usize,
                length: c.chunk_length as usize,
                start_ns: c.message_start_time,
                end_ns: c.message_end_time,
            })
            .collect();
        for c in &self.chunks {
            self.indexed_record(c.offset as u64, c.length as u64, op::CHUNK, "chunk")?;
        }
        for index in &summary.metadata_indexes {
            let body = self.indexed_record(index.offset, index.length, op::METADATA, "metadata")?;
            match mcap::parse_record(op::METADATA, body).map_err(|e| self.mcap_err(e))? {
                Record::Metadata(m) => self.add_metadata(&m)?,
                _ => return Err(DataError::format(&self.path, "metadata index points at a non-metadata record")),
            }
        }
        for index in &summary.attachment_indexes {
            let body = self.indexed_record(index.offset, index.length, op::ATTACHMENT, "attachment")?;
            match mcap::parse_record(op::ATTACHMENT, body).map_err(|e| self.mcap_err(e))? {
                Record::Attachment { header, data, .. } => self.attachments.push(AttachmentData {
                    name: header.name,
                    media_type: header.media_type,
                    data: data.into_owned(),
                }),
                _ => return Err(DataError::format(&self.path, "attachment index points at a non-attachment record")),
            }
        }
        Ok(())
    }

    /// Walks the records from the start, keeping everything up to the first
    /// incomplete or corrupt one.
    fn scan(&mut self, why: String) -> Result<()> {
        let mut pos = mcap::MAGIC.len();
        let mut stop = None;
        while pos < self.mmap.len() {
            let (opcode, body, end) = match records::record_at(&self.mmap, pos) {
                Ok(r) => r,
                Err(e) => {
                    stop = Some(e);
                    break;
                }
            };
            let record = match records::check_record(opcode, body)
                .and_then(|()| mcap::parse_record(opcode, body).map_err(|e| e.to_string()))
            {
                Ok(r) => r,
                Err(e) => {
                    stop = Some(format!("the record at byte {pos} is corrupt ({e})"));
                    break;
                }
            };
            match record {
                Record::Chunk { header, data } => {
                    let chunk = ChunkRef {
                        offset: pos,
                        length: end - pos,
                        start_ns: header.message_start_time,
                        end_ns: header.message_end_time,
                    };
                    let channels = records::chunk_payload(&header, &data).and_then(|payload| {
                        records::chunk_records(&payload)
                            .filter_map(|record| match record {
                                Ok(Record::Channel(c)) => Some(Ok((c.id, c.topic))),
                                Ok(_) => None,
                                Err(e) => Some(Err(e)),
                            })
                            .collect::<std::result::Result<Vec<_>, String>>()
                    });
                    let Ok(channels) = channels else {
                        stop = Some(format!("the chunk at byte {pos} is corrupt"));
                        break;
                    };
                    for (id, topic) in channels {
                        self.add_channel(id, &topic);
                    }
                    self.chunks.push(chunk);
                }
                Record::Channel(c) => self.add_channel(c.id, &c.topic),
                Record::Metadata(m) => self.add_metadata(&m)?,
                Record::Attachment { header, data, .. } => self.attachments.push(AttachmentData {
                    name: header.name,
                    media_type: header.media_type,
                    data: data.into_owned(),
                }),
                Record::DataEnd(_) | Record::Footer(_) => break,
                _ => {}
            }
            pos = end;
        }
        self.recovery = Some(match stop {
            Some(stop) => format!("{why}; recovered by a linear scan that stopped because {stop}"),
            None => format!("{why}; recovered by a linear scan"),
        });
        Ok(())
    }

    fn check_episodes(&mut self) -> Result<()> {
        self.episodes.sort_by_key(|e| e.index);
        for (i, e) in self.episodes.iter().enumerate() {
            if e.index != i {
                return Err(DataError::format(
                    &self.path,
                    format!(
                        "episode records are not numbered 0..{}: found {} at position {i}",
                        self.episodes.len(),
                        e.index
                    ),
                ));
            }
        }
        Ok(())
    }
}
