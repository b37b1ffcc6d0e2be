//! rosbag2 `metadata.yaml` (version 9) and the `offered_qos_profiles` YAML.

use std::collections::BTreeMap;

use ros2_client::qos::{Durability, History, Liveliness, QosProfile, Reliability};
use serde::{Deserialize, Serialize};

/// The rosbag2 metadata version written (what rosbag2 in Jazzy/Kilted writes).
pub const VERSION: u32 = 9;

/// `{sec, nsec}` as rosbag2 writes durations in QoS profiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct QosDuration {
    /// Seconds.
    pub sec: i64,
    /// Nanoseconds.
    pub nsec: i64,
}

/// rosbag2's representation of "infinite" (`RMW_DURATION_INFINITE`, i64::MAX ns).
pub const INFINITE: QosDuration = QosDuration {
    sec: 9_223_372_036,
    nsec: 854_775_807,
};

impl QosDuration {
    fn from_opt(d: Option<std::time::Duration>) -> Self {
        match d {
            None => INFINITE,
            Some(d) => QosDuration {
                sec: d.as_secs() as i64,
                nsec: i64::from(d.subsec_nanos()),
            },
        }
    }
}

/// One offered QoS profile, rosbag2 v9 style (enums as lower-case strings).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct QosYaml {
    /// `keep_last` | `keep_all`.
    pub history: String,
    /// History depth.
    pub depth: u64,
    /// `reliable` | `best_effort`.
    pub reliability: String,
    /// `volatile` | `transient_local`.
    pub durability: String,
    /// Deadline.
    pub deadline: QosDuration,
    /// Lifespan.
    pub lifespan: QosDuration,
    /// `automatic` | `manual_by_topic`.
    pub liveliness: String,
    /// Liveliness lease.
    pub liveliness_lease_duration: QosDuration,
    /// Always false for our topics.
    pub avoid_ros_namespace_conventions: bool,
}

impl From<&QosProfile> for QosYaml {
    fn from(q: &QosProfile) -> Self {
        let (history, depth) = match q.history {
            History::KeepLast { depth } => ("keep_last", depth as u64),
            History::KeepAll => ("keep_all", 0),
        };
        QosYaml {
            history: history.into(),
            depth,
            reliability: match q.reliability {
                Reliability::BestEffort => "best_effort",
                Reliability::Reliable { .. } => "reliable",
            }
            .into(),
            durability: match q.durability {
                Durability::Volatile => "volatile",
                Durability::TransientLocal => "transient_local",
            }
            .into(),
            deadline: QosDuration::from_opt(q.deadline),
            lifespan: QosDuration::from_opt(q.lifespan),
            liveliness: match q.liveliness {
                Liveliness::Automatic => "automatic",
                Liveliness::ManualByTopic => "manual_by_topic",
            }
            .into(),
            liveliness_lease_duration: QosDuration::from_opt(q.liveliness_lease),
            avoid_ros_namespace_conventions: false,
        }
    }
}

/// The YAML string stored in the MCAP channel metadata key `offered_qos_profiles`.
pub fn offered_qos_yaml(profiles: &[QosYaml]) -> String {
    if profiles.is_empty() {
        return String::new();
    }
    serde_yaml_ng::to_string(profiles)
        .unwrap_or_default()
        .trim_end()
        .to_string()
}

/// `{nanoseconds}`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Nanoseconds {
    /// Nanoseconds.
    pub nanoseconds: u64,
}

/// `{nanoseconds_since_epoch}`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SinceEpoch {
    /// Nanoseconds since the Unix epoch.
    pub nanoseconds_since_epoch: u64,
}

/// `topic_metadata`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicMetadata {
    /// Topic name.
    pub name: String,
    /// `pkg/msg/Type`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Always `cdr`.
    pub serialization_format: String,
    /// Offered QoS profiles (a list in v9).
    pub offered_qos_profiles: Vec<QosYaml>,
    /// RIHS01 type hash; empty (not computed by this recorder).
    pub type_description_hash: String,
}

/// An entry of `topics_with_message_count`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicWithCount {
    /// Topic.
    pub topic_metadata: TopicMetadata,
    /// Messages recorded.
    pub message_count: u64,
}

/// An entry of `files`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileInfo {
    /// File name relative to the bag folder.
    pub path: String,
    /// First message.
    pub starting_time: SinceEpoch,
    /// Last − first.
    pub duration: Nanoseconds,
    /// Messages in the file.
    pub message_count: u64,
}

/// `rosbag2_bagfile_information`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BagInfo {
    /// [`VERSION`].
    pub version: u32,
    /// `mcap`.
    pub storage_identifier: String,
    /// Last − first message.
    pub duration: Nanoseconds,
    /// First message.
    pub starting_time: SinceEpoch,
    /// Total messages.
    pub message_count: u64,
    /// Per topic.
    pub topics_with_message_count: Vec<TopicWithCount>,
    /// Empty (no compression).
    pub compression_format: String,
    /// Empty (no compression).
    pub compression_mode: String,
    /// Storage files.
    pub relative_file_paths: Vec<String>,
    /// Per file.
    pub files: Vec<FileInfo>,
    /// Custom key/values (`~` when none).
    pub custom_data: Option<BTreeMap<String, String>>,
    /// ROS distribution the bag was made for.
    pub ros_distro: String,
}

/// The whole `metadata.yaml`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MetadataFile {
    /// The only key.
    pub rosbag2_bagfile_information: BagInfo,
}

impl TopicWithCount {
    /// CDR topic `name` of ROS type `type_name`, offered with `offered`, with `count` messages
    /// (no type hash: this recorder does not compute one).
    pub fn cdr(name: String, type_name: String, offered: Vec<QosYaml>, count: u64) -> Self {
        TopicWithCount {
            topic_metadata: TopicMetadata {
                name,
                type_name,
                serialization_format: "cdr".into(),
                offered_qos_profiles: offered,
                type_description_hash: String::new(),
            },
            message_count: count,
        }
    }
}

impl BagInfo {
    /// The metadata of a bag of one uncompressed MCAP file `file_name`: `total` messages of
    /// `topics`, the first at `start_ns` since the epoch, the last `duration_ns` later.
    pub fn single_mcap(
        file_name: String,
        start_ns: u64,
        duration_ns: u64,
        total: u64,
        topics: Vec<TopicWithCount>,
    ) -> Self {
        BagInfo {
            version: VERSION,
            storage_identifier: "mcap".into(),
            duration: Nanoseconds {
                nanoseconds: duration_ns,
            },
            starting_time: SinceEpoch {
                nanoseconds_since_epoch: start_ns,
            },
            message_count: total,
            topics_with_message_count: topics,
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec![file_name.clone()],
            files: vec![FileInfo {
                path: file_name,
                starting_time: SinceEpoch {
                    nanoseconds_since_epoch: start_ns,
                },
                duration: Nanoseconds {
                    nanoseconds: duration_ns,
                },
                message_count: total,
            }],
            custom_data: None,
            ros_distro: crate::bag::ROS_DISTRO.into(),
        }
    }

    /// YAML of this struct alone (stored in the MCAP `rosbag2` metadata record).
    pub fn to_yaml(&self) -> Result<String, serde_yaml_ng::Error> {
        serde_yaml_ng::to_string(self)
    }

    /// The `metadata.yaml` text.
    pub fn to_file_yaml(&self) -> Result<String, serde_yaml_ng::Error> {
        serde_yaml_ng::to_string(&MetadataFile {
            rosbag2_bagfile_information: self.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qos_yaml_matches_rosbag2_v9() {
        let y = offered_qos_yaml(&[QosYaml::from(&msgs::qos::active_controller())]);
        assert!(
            y.starts_with("- history: keep_last\n  depth: 1\n  reliability: reliable\n"),
            "{y}"
        );
        assert!(y.contains("durability: transient_local"));
        assert!(y.contains("sec: 9223372036\n    nsec: 854775807"));
        assert!(y.contains("avoid_ros_namespace_conventions: false"));
        let back: Vec<QosYaml> = serde_yaml_ng::from_str(&y).unwrap();
        assert_eq!(back[0].depth, 1);
        assert_eq!(offered_qos_yaml(&[]), "");
    }
}
