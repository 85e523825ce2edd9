//! What a trial reports: how it ended (`Outcome`), which procedure labelled it
//! (`Procedure`) and, for observers, which phase it is in (`Phase`).

use serde::{Deserialize, Serialize};

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Outcome {
    Success,
    /// The fingers closed on nothing.
    Empty,
    /// The target did not rise with the palm (or lost a finger) during the lift.
    Slipped,
    /// The target came loose during the tug (or, `released`, fell with the table).
    Dropped,
    /// The gripper pushed into something on the way to the grasp pose.
    Collided,
    /// The fingers closed on another object, not the target.
    OtherObject,
    /// NaN or runaway velocities.
    Unstable,
}

impl Outcome {
    /// The outcome named `s` (as `name` writes it).
    pub fn parse(s: &str) -> Option<Self> {
        Outcome::ALL.into_iter().find(|o| o.name() == s)
    }
    pub const ALL: [Outcome; 7] = [
        Outcome::Success,
        Outcome::Empty,
        Outcome::Slipped,
        Outcome::Dropped,
        Outcome::Collided,
        Outcome::OtherObject,
        Outcome::Unstable,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Empty => "empty",
            Outcome::Slipped => "slipped",
            Outcome::Dropped => "dropped",
            Outcome::Collided => "collided",
            Outcome::OtherObject => "other_object",
            Outcome::Unstable => "unstable",
        }
    }
    /// The label: 1 for a success, 0 for any other decided outcome, and None for `unstable`:
    /// the integrator failed (a body went non-finite or past `explode_speed`), so the trial
    /// says nothing about the grasp, and an unknown is never a failure.
    pub fn score(self) -> Option<u8> {
        match self {
            Outcome::Unstable => None,
            o => Some((o == Outcome::Success) as u8),
        }
    }
}

/// A labelling procedure: `tug` (approach, close, lift, five tugs) or `released` (the
/// authors' table-lowering test).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Procedure {
    Tug,
    Released,
}

impl graspforge_pipeline::params::Finite for Procedure {}

impl Procedure {
    /// Every procedure, in the order of their result slots and `simulations` columns.
    pub const ALL: [Procedure; 2] = [Procedure::Tug, Procedure::Released];
    pub fn parse(s: &str) -> Option<Self> {
        Procedure::ALL.into_iter().find(|p| p.name() == s)
    }
    /// As recipes and column prefixes write it (`tug_score`, `released_outcome`).
    pub fn name(self) -> &'static str {
        match self {
            Procedure::Tug => "tug",
            Procedure::Released => "released",
        }
    }
    /// Its index in a trial's `[Option<TrialResult>; 2]`.
    pub fn slot(self) -> usize {
        self as usize
    }
}

/// Phases, for observers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Approach,
    Close,
    Lift,
    Tug,
    LowerTable,
}
