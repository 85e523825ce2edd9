//! Tables the engine itself writes for every stage.

use super::*;

pub const REJECTS: &str = "rejects";

table! {
    /// Per-item failures of a shard: the run goes on, the reason is kept.
    pub fn rejects() {
        name: REJECTS,
        version: 1,
        doc: "One row per item a stage refused (a bad mesh, a failed drop...). Key: (stage, shard_id, item).",
        fields: vec![
            field("stage", DataType::Utf8, false, "", "stage that refused the item"),
            field("shard_id", DataType::Utf8, false, "", "logical shard the item belongs to"),
            field("item", DataType::Utf8, false, "", "id of the refused item"),
            field("file", DataType::Utf8, true, "", "input file the item came from, if any"),
            field("field", DataType::Utf8, true, "", "field or element at fault (e.g. `vertex 12`), if known"),
            field("reason", DataType::Utf8, false, "", "stable reason code (snake_case), one per failure kind"),
            field("detail", DataType::Utf8, false, "", "human-readable explanation"),
        ],
    }
}
