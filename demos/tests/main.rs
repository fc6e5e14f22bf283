//! The command-line tests: each module runs the built `tetralod` binary on
//! one subject. One test binary for all of them (a binary per file spent
//! the build linking).

mod cli;
mod cli_fig7_slice;
mod cli_refusals;
mod common;
mod encode_streaming;
mod fly;
mod io_faults;
mod viewer;
