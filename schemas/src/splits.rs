//! The held-out split: `object_splits` (stage `splits`). Each scene's split and tag are
//! columns of `scenes`, which applies the rule as it draws the scene's objects.

use super::*;

pub const OBJECT_SPLITS: &str = "object_splits";

table! {
    pub fn object_splits() {
        name: OBJECT_SPLITS,
        version: 1,
        doc: "One row per object: whether it is held out as novel (never in a train or val scene). Key: object_id, joins objects.",
        fields: vec![
            field("object_id", DataType::Utf8, false, "", "joins objects.object_id"),
            field("novel", DataType::Boolean, false, "", "held out: appears only in test scenes tagged `novel`"),
        ],
    }
}
