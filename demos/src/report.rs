//! Output conventions: human text on stdout, or with `--json` one JSON
//! object on stdout and the human text on stderr.

pub struct Report {
    json: bool,
}

impl Report {
    pub fn new(json: bool) -> Self {
        Report { json }
    }

    /// A line for people.
    pub fn say(&self, line: impl AsRef<str>) {
        if self.json {
            eprintln!("{}", line.as_ref());
        } else {
            print_out(line.as_ref());
        }
    }

    /// The machine-readable result (printed only with `--json`).
    pub fn json(&self, value: &serde_json::Value) {
        if self.json {
            print_out(&serde_json::to_string_pretty(value).expect("JSON values serialise"));
        }
    }
}

/// Writes a line to stdout. A reader that went away (`tetralod info … |
/// head`) only loses the rest of the text: the command still finishes its
/// work, and nothing panics.
fn print_out(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout().lock(), "{line}");
}

/// A `KEY: N kB` field of a Linux `/proc` file (`/proc/meminfo`,
/// `/proc/self/status`), in KiB; `None` where the system does not say.
pub fn proc_kib(file: &str, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(file).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}
