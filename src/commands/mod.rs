//! The subcommands.

pub mod anatomy;
pub mod check;
pub mod scan;
