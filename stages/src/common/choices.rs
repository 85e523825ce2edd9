//! The choices recipes make by name, as enums: a bad value fails at parse time with the
//! key path and the values allowed (`scenes.support: unknown variant `tray`, expected `table`
//! or `bin``), and the code matches on variants instead of comparing strings.

use graspforge_pipeline::params::Finite;
use serde::{Deserialize, Serialize};

/// Which source a preset's defaults follow (see docs/reference.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The authors' released code.
    Released,
    /// The paper's text.
    Paper,
}

/// What the scene's objects are dropped onto.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Support {
    Table,
    Bin,
}

impl Support {
    pub fn name(self) -> &'static str {
        match self {
            Support::Table => "table",
            Support::Bin => "bin",
        }
    }
}

impl Finite for Preset {}
impl Finite for Support {}
