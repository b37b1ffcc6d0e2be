//! Recovering the bag of a killed recorder (`record --recover DIR`, like `ros2 bag reindex`).
//!
//! A SIGKILLed recorder leaves an MCAP file without summary section and footer (and possibly a
//! half-written last chunk) plus a `metadata.yaml` from its last flush. Readers that need the
//! footer (rosbags) refuse such a file; streaming readers (the `mcap` Python package's
//! `make_reader` falls back to streaming) read it up to the damaged tail. [`recover`] reads every
//! complete record, writes a complete indexed file in its place (the original is kept as
//! `*.mcap.truncated`), and rewrites `metadata.yaml` with the real counts.

use std::{
    collections::BTreeMap,
    fs,
    io::BufWriter,
    path::{Path, PathBuf},
};

use mcap::sans_io::LinearReaderOptions;

use crate::{
    bag::{finish_mcap, write_metadata_yaml, BagError},
    metadata::{BagInfo, QosYaml, TopicWithCount},
};

/// What [`recover`] did.
#[derive(Debug, Clone)]
pub struct Recovered {
    /// The rewritten file.
    pub file: PathBuf,
    /// Messages kept.
    pub messages: u64,
    /// Where the original went.
    pub original: PathBuf,
    /// Why reading stopped (`None` if the file ended cleanly).
    pub stopped_by: Option<String>,
    /// The new metadata.
    pub info: BagInfo,
}

fn io(context: String) -> impl FnOnce(std::io::Error) -> BagError {
    move |source| BagError::Io { context, source }
}

/// Recover the `.mcap` file of bag folder `dir`.
pub fn recover(dir: &Path) -> Result<Recovered, BagError> {
    let mcap_file = fs::read_dir(dir)
        .map_err(io(format!("read {}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .ok_or_else(|| BagError::BadPath(dir.join("*.mcap")))?;
    let bytes = fs::read(&mcap_file).map_err(io(format!("read {}", mcap_file.display())))?;
    let file_name = mcap_file
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| BagError::BadPath(mcap_file.clone()))?
        .to_string();
    let tmp = mcap_file.with_extension("mcap.recovering");
    let out = fs::File::create(&tmp).map_err(io(format!("create {}", tmp.display())))?;
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!(
            "ode-ros2-control record --recover ",
            env!("CARGO_PKG_VERSION")
        ))
        .compression(None)
        .create(BufWriter::new(out))?;

    struct Topic {
        type_name: String,
        offered: Vec<QosYaml>,
        count: u64,
    }
    let mut topics: BTreeMap<String, Topic> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    let (mut first, mut last, mut total) = (u64::MAX, 0u64, 0u64);
    let mut stopped_by = None;
    let reader = mcap::io::MessageReader::new_with_options(
        std::io::Cursor::new(&bytes[..]),
        LinearReaderOptions::default().with_skip_end_magic(true),
    );
    for message in reader {
        match message {
            Ok(m) => {
                writer.write(&m)?;
                total += 1;
                first = first.min(m.log_time);
                last = last.max(m.log_time);
                let topic = topics.entry(m.channel.topic.clone()).or_insert_with(|| {
                    order.push(m.channel.topic.clone());
                    Topic {
                        type_name: m
                            .channel
                            .schema
                            .as_ref()
                            .map(|s| s.name.clone())
                            .unwrap_or_default(),
                        offered: m
                            .channel
                            .metadata
                            .get("offered_qos_profiles")
                            .and_then(|y| serde_yaml_ng::from_str(y).ok())
                            .unwrap_or_default(),
                        count: 0,
                    }
                });
                topic.count += 1;
            }
            Err(e) => {
                stopped_by = Some(e.to_string());
                break;
            }
        }
    }
    let (start, duration) = if total == 0 {
        (0, 0)
    } else {
        (first, last - first)
    };
    let with_counts = order
        .iter()
        .filter_map(|name| {
            let t = topics.get(name)?;
            Some(TopicWithCount::cdr(
                name.clone(),
                t.type_name.clone(),
                t.offered.clone(),
                t.count,
            ))
        })
        .collect();
    let info = BagInfo::single_mcap(file_name, start, duration, total, with_counts);
    finish_mcap(&mut writer, &info)?;
    drop(writer);
    let original = mcap_file.with_extension("mcap.truncated");
    fs::rename(&mcap_file, &original).map_err(io("keep original".into()))?;
    fs::rename(&tmp, &mcap_file).map_err(io("replace mcap".into()))?;
    write_metadata_yaml(dir, &info)?;
    Ok(Recovered {
        file: mcap_file,
        messages: total,
        original,
        stopped_by,
        info,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BagWriter, TopicSpec};

    #[test]
    fn recovers_a_truncated_file() {
        let dir = std::env::temp_dir().join(format!("record-recover-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let mut bag = BagWriter::create(&dir, 1024).unwrap();
        let t = bag
            .add_topic(TopicSpec::stack_topic("/joint_states").unwrap())
            .unwrap();
        let msg = msgs::cdr::encode(&msgs::JointState::single(
            Default::default(),
            "ankle",
            1.0,
            2.0,
            3.0,
        ))
        .unwrap();
        for i in 0..50 {
            bag.write(t, 10 + i, 10 + i, &msg).unwrap();
        }
        bag.flush().unwrap();
        for i in 50..60 {
            bag.write(t, 10 + i, 10 + i, &msg).unwrap();
        }
        // Simulate SIGKILL: drop without finish() would still flush the BufWriter, so copy
        // the file as it is on disk now and cut it in the middle of the next chunk.
        let name = format!("{}_0.mcap", dir.file_name().unwrap().to_str().unwrap());
        let on_disk = fs::read(dir.join(&name)).unwrap();
        std::mem::forget(bag);
        let mut cut = on_disk.clone();
        cut.extend_from_slice(&[0x06, 0x10, 0x00]); // start of a chunk record, then nothing
        fs::write(dir.join(&name), &cut).unwrap();
        let r = recover(&dir).unwrap();
        assert!(r.messages >= 50, "{r:?}");
        let bytes = fs::read(&r.file).unwrap();
        assert!(mcap::Summary::read(&bytes).unwrap().is_some());
        assert_eq!(
            r.info.topics_with_message_count[0].message_count,
            r.messages
        );
        assert_eq!(
            r.info.topics_with_message_count[0]
                .topic_metadata
                .offered_qos_profiles[0]
                .depth,
            10
        );
        fs::remove_dir_all(&dir).unwrap();
    }
}
