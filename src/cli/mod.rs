//! Command-line front end: argument parsing and progress only.

pub mod simulate;
