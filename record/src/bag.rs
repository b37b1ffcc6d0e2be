//! The rosbag2 MCAP bag writer.

use std::{
    collections::{BTreeMap, HashMap},
    fs::{self, File},
    io::BufWriter,
    path::{Path, PathBuf},
};

use ros2_client::QosProfile;

use crate::metadata::{offered_qos_yaml, BagInfo, QosYaml, TopicWithCount};

/// Default MCAP chunk size: small, so little is lost if the recorder is killed.
pub const DEFAULT_CHUNK_SIZE: u64 = 64 * 1024;

/// The ROS distribution written into the bag.
pub const ROS_DISTRO: &str = "kilted";

/// Errors of the bag writer.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The output folder exists and is not empty (like `ros2 bag record`, we never overwrite).
    #[error("output folder {0} already exists and is not empty")]
    Exists(PathBuf),
    /// The output path has no usable final component.
    #[error("invalid output path {0}")]
    BadPath(PathBuf),
    /// No `ros2msg` definition is known for a type.
    #[error("cannot record {topic}: {source}")]
    Schema {
        /// Topic.
        topic: String,
        /// Cause.
        #[source]
        source: msgs::definitions::SchemaError,
    },
    /// Unknown topic index.
    #[error("unknown topic index {0}")]
    UnknownTopic(usize),
    /// I/O.
    #[error("{context}: {source}")]
    Io {
        /// What we were doing.
        context: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// MCAP.
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    /// YAML.
    #[error("metadata.yaml: {0}")]
    Yaml(#[from] serde_yaml_ng::Error),
}

fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> BagError {
    let context = context.into();
    move |source| BagError::Io { context, source }
}

/// A topic to record.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicSpec {
    /// Topic name, e.g. `/joint_states`.
    pub name: String,
    /// ROS type, e.g. `sensor_msgs/msg/JointState`.
    pub type_name: String,
    /// The QoS written as `offered_qos_profiles`.
    pub qos: QosProfile,
}

impl TopicSpec {
    /// The spec of one of the stack's topics (type and QoS from `msgs`).
    pub fn stack_topic(name: &str) -> Option<TopicSpec> {
        Some(TopicSpec {
            name: name.to_string(),
            type_name: msgs::topics::type_of(name)?.to_string(),
            qos: msgs::qos::for_topic(name)?,
        })
    }
}

struct TopicState {
    spec: TopicSpec,
    offered: Vec<QosYaml>,
    channel_id: u16,
    count: u64,
    sequence: u32,
}

/// Writes one rosbag2 bag folder (`DIR/DIR_0.mcap` + `DIR/metadata.yaml`).
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<TopicState>,
    schemas: HashMap<String, u16>,
    first_ns: Option<u64>,
    last_ns: u64,
    total: u64,
}

impl BagWriter {
    /// Create the bag folder and open its MCAP file.
    pub fn create(dir: &Path, chunk_size: u64) -> Result<BagWriter, BagError> {
        if dir.exists() {
            let empty = fs::read_dir(dir)
                .map_err(io(format!("read {}", dir.display())))?
                .next()
                .is_none();
            if !empty {
                return Err(BagError::Exists(dir.to_path_buf()));
            }
        }
        let base = dir
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| !n.is_empty())
            .ok_or_else(|| BagError::BadPath(dir.to_path_buf()))?;
        fs::create_dir_all(dir).map_err(io(format!("create {}", dir.display())))?;
        let file_name = format!("{base}_0.mcap");
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(io(format!("create {}", path.display())))?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!(
                "ode-ros2-control record ",
                env!("CARGO_PKG_VERSION")
            ))
            .compression(None)
            .chunk_size(Some(chunk_size.max(1024)))
            .create(BufWriter::new(file))?;
        let bag = BagWriter {
            dir: dir.to_path_buf(),
            file_name,
            writer: Some(writer),
            topics: Vec::new(),
            schemas: HashMap::new(),
            first_ns: None,
            last_ns: 0,
            total: 0,
        };
        bag.write_metadata_yaml()?;
        Ok(bag)
    }

    fn writer(&mut self) -> &mut mcap::Writer<BufWriter<File>> {
        // Only `finish` takes the writer, and it consumes self.
        self.writer.as_mut().expect("writer present until finish")
    }

    /// Register a topic (schema + channel); returns its index for [`Self::write`].
    pub fn add_topic(&mut self, spec: TopicSpec) -> Result<usize, BagError> {
        let schema_id = match self.schemas.get(&spec.type_name) {
            Some(id) => *id,
            None => {
                let text =
                    msgs::definitions::ros2msg_schema(&spec.type_name).map_err(|source| {
                        BagError::Schema {
                            topic: spec.name.clone(),
                            source,
                        }
                    })?;
                let ty = spec.type_name.clone();
                let id = self.writer().add_schema(&ty, "ros2msg", text.as_bytes())?;
                self.schemas.insert(ty, id);
                id
            }
        };
        let offered = vec![QosYaml::from(&spec.qos)];
        let mut meta = BTreeMap::new();
        meta.insert(
            "offered_qos_profiles".to_string(),
            offered_qos_yaml(&offered),
        );
        let name = spec.name.clone();
        let channel_id = self.writer().add_channel(schema_id, &name, "cdr", &meta)?;
        self.topics.push(TopicState {
            spec,
            offered,
            channel_id,
            count: 0,
            sequence: 0,
        });
        Ok(self.topics.len() - 1)
    }

    /// The index of a registered topic.
    pub fn topic_index(&self, name: &str) -> Option<usize> {
        self.topics.iter().position(|t| t.spec.name == name)
    }

    /// Record one message: `data` is the CDR payload with its encapsulation header.
    pub fn write(
        &mut self,
        topic: usize,
        log_ns: u64,
        publish_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let t = self
            .topics
            .get_mut(topic)
            .ok_or(BagError::UnknownTopic(topic))?;
        t.sequence = t.sequence.wrapping_add(1);
        t.count += 1;
        let header = mcap::records::MessageHeader {
            channel_id: t.channel_id,
            sequence: t.sequence,
            log_time: log_ns,
            publish_time: publish_ns,
        };
        self.writer().write_to_known_channel(&header, data)?;
        self.total += 1;
        self.first_ns = Some(self.first_ns.map_or(log_ns, |f| f.min(log_ns)));
        self.last_ns = self.last_ns.max(log_ns);
        Ok(())
    }

    /// Close the open chunk, push it to the OS, and rewrite `metadata.yaml` — after this, a
    /// SIGKILL loses nothing written so far (see [`crate::recover`]).
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.writer().flush()?;
        self.write_metadata_yaml()
    }

    /// Messages recorded so far.
    pub fn message_count(&self) -> u64 {
        self.total
    }

    /// The bag's current metadata.
    pub fn info(&self) -> BagInfo {
        let start = self.first_ns.unwrap_or(0);
        let duration = self.first_ns.map_or(0, |f| self.last_ns - f);
        let topics = self
            .topics
            .iter()
            .map(|t| {
                TopicWithCount::cdr(
                    t.spec.name.clone(),
                    t.spec.type_name.clone(),
                    t.offered.clone(),
                    t.count,
                )
            })
            .collect();
        BagInfo::single_mcap(self.file_name.clone(), start, duration, self.total, topics)
    }

    fn write_metadata_yaml(&self) -> Result<(), BagError> {
        write_metadata_yaml(&self.dir, &self.info())
    }

    /// Finish the MCAP file (rosbag2 metadata record, summary, index, footer) and write the
    /// final `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagInfo, BagError> {
        let info = self.info();
        let mut writer = self.writer.take().expect("writer present until finish");
        finish_mcap(&mut writer, &info)?;
        let mut inner = writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(io("flush mcap"))?;
        inner.get_ref().sync_all().map_err(io("sync mcap"))?;
        write_metadata_yaml(&self.dir, &info)?;
        Ok(info)
    }
}

/// End an MCAP file of a bag: the rosbag2 metadata record (`info` as YAML, the distribution),
/// then the summary, index and footer.
pub(crate) fn finish_mcap<W: std::io::Write + std::io::Seek>(
    writer: &mut mcap::Writer<W>,
    info: &BagInfo,
) -> Result<(), BagError> {
    let mut meta = BTreeMap::new();
    meta.insert("serialized_metadata".to_string(), info.to_yaml()?);
    meta.insert("ROS_DISTRO".to_string(), ROS_DISTRO.to_string());
    writer.write_metadata(&mcap::records::Metadata {
        name: "rosbag2".into(),
        metadata: meta,
    })?;
    writer.finish()?;
    Ok(())
}

/// Atomically (write + rename) replace `dir/metadata.yaml`.
pub fn write_metadata_yaml(dir: &Path, info: &BagInfo) -> Result<(), BagError> {
    let tmp = dir.join("metadata.yaml.tmp");
    fs::write(&tmp, info.to_file_yaml()?).map_err(io(format!("write {}", tmp.display())))?;
    fs::rename(&tmp, dir.join("metadata.yaml")).map_err(io("rename metadata.yaml"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{JointState, StringMsg};

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("record-test-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn writes_a_readable_bag() {
        let dir = tmpdir("bag");
        let mut bag = BagWriter::create(&dir, 4096).unwrap();
        let js = bag
            .add_topic(TopicSpec::stack_topic("/joint_states").unwrap())
            .unwrap();
        let ac = bag
            .add_topic(TopicSpec::stack_topic("/active_controller").unwrap())
            .unwrap();
        for i in 0..100u64 {
            let m = JointState::single(Default::default(), "ankle", i as f64, 0.0, 0.0);
            bag.write(js, 1_000 + i, 1_000 + i, &msgs::cdr::encode(&m).unwrap())
                .unwrap();
        }
        bag.write(
            ac,
            5_000,
            5_000,
            &msgs::cdr::encode(&StringMsg::new("lqr")).unwrap(),
        )
        .unwrap();
        bag.flush().unwrap();
        let info = bag.finish().unwrap();
        assert_eq!(info.message_count, 101);
        assert_eq!(info.duration.nanoseconds, 4_000);
        assert_eq!(info.topics_with_message_count[0].message_count, 100);

        let bytes = fs::read(dir.join(format!(
            "{}_0.mcap",
            dir.file_name().unwrap().to_str().unwrap()
        )))
        .unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.stats.unwrap().message_count, 101);
        let mut n = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.channel.message_encoding, "cdr");
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "ros2msg");
            if m.channel.topic == "/joint_states" {
                let back: JointState = msgs::cdr::decode(&m.data).unwrap();
                assert_eq!(back.position, vec![n as f64]);
                n += 1;
            }
        }
        assert_eq!(n, 100);
        let yaml = fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        assert!(yaml.contains("storage_identifier: mcap"));
        assert!(BagWriter::create(&dir, 4096).is_err(), "must not overwrite");
        fs::remove_dir_all(&dir).unwrap();
    }
}
