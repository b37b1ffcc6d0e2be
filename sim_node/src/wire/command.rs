//! `/joint_command` decoded in place: a [`Command`] is a
//! [`msgs::seed::JointStateView`], which holds what validation reads of a
//! `sensor_msgs/JointState` in fixed-size fields, so decoding one allocates
//! nothing; its names are matched against the sim's joints when it is
//! validated ([`CommandFields::slots`]). The bounds of
//! [`super::DECODE_LIMITS`] apply as the fields are decoded, exactly as for
//! any other sample ([`msgs::seed`]).

use control::{match_names, NameMismatch, MAX_JOINTS};
use msgs::seed::{JointStateSeed, JointStateView};
use msgs::{JointState, Time};

/// A `/joint_command` sample decoded in place.
pub type Command = JointStateView;

/// The seed that decodes a `/joint_command` sample into a [`Command`].
pub type CommandSeed = JointStateSeed;

/// What a command carries that validation reads, however it was decoded: a
/// whole [`JointState`] or a [`Command`] decoded in place.
pub trait CommandFields {
    /// `header.frame_id`.
    fn frame_id(&self) -> &str;
    /// `header.stamp`.
    fn stamp(&self) -> Time;
    /// Elements of `position`.
    fn position_len(&self) -> usize;
    /// The sim's index of each name, by [`match_names`] against `joints`.
    fn slots(&self, joints: &[&str]) -> Result<[usize; MAX_JOINTS], NameMismatch>;
    /// Elements of `velocity`, and the values when there are at most
    /// [`MAX_JOINTS`] of them.
    fn velocity(&self) -> (usize, &[f64]);
    /// Elements of `effort`, and the values when there are at most
    /// [`MAX_JOINTS`] of them.
    fn effort(&self) -> (usize, &[f64]);
}

impl CommandFields for JointState {
    fn frame_id(&self) -> &str {
        &self.header.frame_id
    }
    fn stamp(&self) -> Time {
        self.header.stamp
    }
    fn position_len(&self) -> usize {
        self.position.len()
    }
    fn slots(&self, joints: &[&str]) -> Result<[usize; MAX_JOINTS], NameMismatch> {
        match_names(&self.name, joints)
    }
    fn velocity(&self) -> (usize, &[f64]) {
        (self.velocity.len(), &self.velocity)
    }
    fn effort(&self) -> (usize, &[f64]) {
        (self.effort.len(), &self.effort)
    }
}

impl CommandFields for Command {
    fn frame_id(&self) -> &str {
        JointStateView::frame_id(self)
    }
    fn stamp(&self) -> Time {
        self.stamp
    }
    fn position_len(&self) -> usize {
        self.position.len()
    }
    fn slots(&self, joints: &[&str]) -> Result<[usize; MAX_JOINTS], NameMismatch> {
        let n = self.names_len();
        if n > MAX_JOINTS {
            // What `match_names` says of any list longer than a model can be.
            return Err(NameMismatch::Count {
                expected: joints.len(),
                got: n,
            });
        }
        match_names(self.names(), joints)
    }
    fn velocity(&self) -> (usize, &[f64]) {
        (self.velocity.len(), self.velocity.as_slice())
    }
    fn effort(&self) -> (usize, &[f64]) {
        (self.effort.len(), self.effort.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::seed::{DecodeLimits, OverflowCell};
    use msgs::Header;

    const LIM: DecodeLimits = DecodeLimits {
        max_elements: 4,
        max_string_bytes: 16,
    };
    const LEG: &[&str] = &["ankle", "hip"];

    fn seed() -> CommandSeed {
        CommandSeed {
            limits: LIM,
            overflow: OverflowCell::default(),
        }
    }

    fn decode(seed: CommandSeed, bytes: &[u8]) -> Result<Command, msgs::cdr::CdrError> {
        msgs::seed::decode_seeded(seed, bytes)
    }

    fn js(frame: &str, names: &[&str], vel: &[f64], eff: &[f64]) -> JointState {
        JointState {
            header: Header::new(Time { sec: 3, nanosec: 7 }, frame),
            name: names.iter().map(|s| s.to_string()).collect(),
            position: vec![],
            velocity: vel.to_vec(),
            effort: eff.to_vec(),
        }
    }

    /// The fields validation reads, as owned values.
    type Fields = (
        String,
        Time,
        usize,
        Result<[usize; MAX_JOINTS], NameMismatch>,
        (usize, Vec<f64>),
        (usize, Vec<f64>),
    );

    fn fields(c: &impl CommandFields, joints: &[&str]) -> Fields {
        let (v, e) = (c.velocity(), c.effort());
        (
            c.frame_id().to_owned(),
            c.stamp(),
            c.position_len(),
            c.slots(joints),
            (v.0, v.1.to_vec()),
            (e.0, e.1.to_vec()),
        )
    }

    #[test]
    fn holds_what_validation_reads_of_the_whole_message() {
        let many: Vec<f64> = (0..10).map(f64::from).collect();
        let cases = [
            js("lqr@sim#1", &["ankle", "hip"], &[], &[1.0, 2.0]),
            js("lqr", &["hip", "ankle"], &[0.5, -0.5], &[20.0, 10.0]),
            js("", &["ankle"], &[], &[1.0]),
            js("c", &["ankle", "ankle"], &[], &[1.0, 2.0]),
            js("c", &["knee", "hip"], &[], &[1.0, 2.0]),
            js("c", &["ankle", "hip", "knee"], &[1.0], &[]),
            js("c", &[], &[], &[]),
        ];
        for m in cases {
            let c = decode(seed(), &msgs::cdr::encode(&m).unwrap()).unwrap();
            assert_eq!(fields(&c, LEG), fields(&m, LEG), "{m:?}");
        }
        // Up to the sequence bound, longer lists than a model's are kept as counts.
        let lim = CommandSeed {
            limits: DecodeLimits {
                max_elements: 64,
                max_string_bytes: 16,
            },
            ..seed()
        };
        let names = vec!["hip"; 10];
        let mut m = js("c", &names, &many, &many);
        m.position = many.clone();
        let c = decode(lim, &msgs::cdr::encode(&m).unwrap()).unwrap();
        let f = fields(&c, LEG);
        assert_eq!(f.2, 10);
        assert_eq!(f.3, fields(&m, LEG).3);
        assert_eq!((f.4 .0, f.5 .0), (10, 10));
    }
}
