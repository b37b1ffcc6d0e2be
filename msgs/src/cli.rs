//! Flag parsing for the stack's binaries: `--help` / `--version` as usual, any
//! other flag error as **one** line `PROG: error: ...` and exit code 2 (clap
//! alone prints a usage block), so scripts and logs see one clear reason.

/// Parse the process arguments into `T` or exit 2 with one line.
pub fn parse_or_exit<T: clap::Parser>(prog: &str) -> T {
    match T::try_parse() {
        Ok(v) => v,
        Err(e) => match e.kind() {
            clap::error::ErrorKind::DisplayHelp
            | clap::error::ErrorKind::DisplayVersion
            | clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => e.exit(),
            _ => {
                eprintln!("{prog}: {}", one_line(&e.to_string()));
                std::process::exit(2);
            }
        },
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
