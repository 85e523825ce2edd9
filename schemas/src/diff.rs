//! What `graspforge diff A B --changes FILE` writes: one row per trial that differs.

use super::*;

pub const TRIAL_CHANGES: &str = "trial_changes";

table! {
    pub fn trial_changes() {
        name: TRIAL_CHANGES,
        version: 1,
        doc: "One row per trial whose labels differ between two dataset versions A and B. Key: the candidate key.",
        let o = |n: &'static str, doc: &'static str| field(n, DataType::Utf8, true, "", doc);
        fields: [candidate_key("joins candidates"), vec![
            field("change", DataType::Utf8, false, "", "`added` (only in B), `removed` (only in A) or `changed` (an outcome differs)"),
            o("tug_before", "tug outcome in A"),
            o("tug_after", "tug outcome in B"),
            o("released_before", "released outcome in A"),
            o("released_after", "released outcome in B"),
        ]].concat(),
    }
}
