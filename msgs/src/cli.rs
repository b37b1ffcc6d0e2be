//! Flag parsing for the stack's binaries: `--help` / `--version` as usual, any
//! other flag error as **one** line `PROG: error: ...` and exit code 2 (clap
//! alone prints a usage block), so scripts and logs see one clear reason.
//!
//! The nodes parse with [`parse_node_or_exit`]: the `--ros-args` sections are split off
//! first ([`crate::ros_args::split_ros_args`]), clap sees the rest, and
//! [`CommandLine::flags_for`] drops the own flags a later `-p` replaces.

use clap::parser::ValueSource;
use clap::{ArgMatches, Parser};

use crate::ros_args::{split_ros_args, NodeArgs, RosArgsError, SplitArgs};

/// Parse the process arguments into `T` or exit 2 with one line.
pub fn parse_or_exit<T: Parser>(prog: &str) -> T {
    match T::try_parse() {
        Ok(v) => v,
        Err(e) => exit_for(prog, e),
    }
}

fn exit_for(prog: &str, e: clap::Error) -> ! {
    match e.kind() {
        clap::error::ErrorKind::DisplayHelp
        | clap::error::ErrorKind::DisplayVersion
        | clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => e.exit(),
        _ => {
            eprintln!("{prog}: {}", one_line(&e.to_string()));
            std::process::exit(2);
        }
    }
}

/// A node's command line: its own flags as clap parsed them, and the `--ros-args` split off.
#[derive(Debug)]
pub struct CommandLine<T> {
    /// The own flags as given (before [`CommandLine::flags_for`]).
    pub cli: T,
    /// The split command line (the ROS sections in `split.ros`).
    pub split: SplitArgs,
    matches: ArgMatches,
}

/// Why a node's command line was refused.
#[derive(Debug, thiserror::Error)]
pub enum CommandLineError {
    /// A `--ros-args` section.
    #[error("error: {0}")]
    Ros(#[from] RosArgsError),
    /// The node's own flags.
    #[error(transparent)]
    Flags(#[from] clap::Error),
}

/// Split off the `--ros-args` and parse the rest into `T`.
pub fn parse_node<T: Parser, I, S>(argv: I) -> Result<CommandLine<T>, CommandLineError>
where
    I: IntoIterator<Item = S>,
    S: Into<String>,
{
    let split = split_ros_args(argv)?;
    let matches = T::command().try_get_matches_from(&split.own)?;
    let cli = T::from_arg_matches(&matches)?;
    Ok(CommandLine {
        cli,
        split,
        matches,
    })
}

/// [`parse_node`] on the process arguments, or exit 2 with one line.
pub fn parse_node_or_exit<T: Parser>(prog: &str) -> CommandLine<T> {
    match parse_node(std::env::args()) {
        Ok(c) => c,
        Err(CommandLineError::Flags(e)) => exit_for(prog, e),
        Err(e @ CommandLineError::Ros(_)) => {
            eprintln!("{prog}: {e}");
            std::process::exit(2);
        }
    }
}

/// Everything a node's `main` does before its own configuration: split and parse the command
/// line, apply the `--ros-args` to the node `default_name(&flags)` would name, install the log
/// filter, and drop the flags a later `-p` replaces. Any refusal is one line and exit 2.
pub fn node_or_exit<T: Parser>(
    prog: &str,
    default_name: impl FnOnce(&T) -> String,
    aliases: &[(&str, &str)],
) -> (T, NodeArgs) {
    let line = parse_node_or_exit::<T>(prog);
    let node = match NodeArgs::new(line.split.ros.clone(), &default_name(&line.cli)) {
        Ok(n) => n,
        Err(e) => {
            eprintln!("{prog}: error: {e}");
            std::process::exit(2);
        }
    };
    crate::logging::init_with(node.log_filter());
    match line.flags_for(&node, aliases) {
        Ok(cli) => (cli, node),
        Err(e) => exit_for(prog, e),
    }
}

impl<T: Parser> CommandLine<T> {
    /// The own flags without those a later `-p` / `--params-file` of a ROS section replaces
    /// (their value then comes from `node.params`). A parameter's flag is the clap argument of
    /// the same id, or the one `aliases` names (`("active_controller", "active")`).
    pub fn flags_for(&self, node: &NodeArgs, aliases: &[(&str, &str)]) -> Result<T, clap::Error> {
        let mut m = self.matches.clone();
        for (name, _) in node.param_positions() {
            let id = aliases
                .iter()
                .find(|(p, _)| *p == name)
                .map_or(name, |(_, id)| *id);
            if !m.try_contains_id(id).unwrap_or(false)
                || m.value_source(id) != Some(ValueSource::CommandLine)
            {
                continue;
            }
            let flag_at = m
                .indices_of(id)
                .and_then(|i| i.max())
                .and_then(|own| self.split.argv_index(own));
            if flag_at.is_some_and(|f| node.beats_flag(name, f)) {
                let _ = m.try_clear_id(id);
            }
        }
        T::from_arg_matches(&m)
    }
}

/// The first non-empty line of a clap error, `error: ` prefix kept.
fn one_line(text: &str) -> String {
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("error: bad arguments")
        .to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    #[command(allow_negative_numbers = true)]
    struct Demo {
        #[arg(long)]
        x: Option<f64>,
    }

    #[test]
    fn a_later_param_replaces_a_flag_an_earlier_one_does_not() {
        let parse = |line: &str| {
            let c = parse_node::<Demo, _, _>(line.split_whitespace()).unwrap();
            let node = NodeArgs::new(c.split.ros.clone(), "demo").unwrap();
            (
                c.flags_for(&node, &[]).unwrap().x,
                node.params.get("x").cloned(),
            )
        };
        let (flag, param) = parse("demo --x 1 --ros-args -p x:=2.0");
        assert_eq!((flag, param.and_then(|p| p.as_f64())), (None, Some(2.0)));
        let (flag, param) = parse("demo --ros-args -p x:=2.0 -- --x 1");
        assert_eq!(
            (flag, param.and_then(|p| p.as_f64())),
            (Some(1.0), Some(2.0))
        );
        assert_eq!(parse("demo --x 3").0, Some(3.0));
        let e = parse_node::<Demo, _, _>(["demo", "--ros-args", "--enclave", "/e"]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "error: --ros-args: --enclave is not supported by this node"
        );
    }

    #[test]
    fn errors_are_one_line_and_negative_numbers_are_values() {
        let e = Demo::try_parse_from(["demo", "--bogus"])
            .unwrap_err()
            .to_string();
        let l = one_line(&e);
        assert!(l.starts_with("error:") && l.contains("--bogus"), "{l}");
        assert!(!l.contains('\n'));
        assert_eq!(
            Demo::try_parse_from(["demo", "--x", "-0.5"]).unwrap().x,
            Some(-0.5)
        );
    }
}
