//! `prfit`: the command-line interface.

fn main() {}
