//! Tables of the held-out split: `object_splits` (stage `splits`) and `splits` (stage `scenes`,
//! which applies the rule as it draws each scene's objects).

use super::*;

pub const OBJECT_SPLITS: &str = "object_splits";
pub const SPLITS: &str = "splits";

pub fn object_splits() -> TableSchema {
    // Built once: every call shares the first one.
    static TABLE: std::sync::LazyLock<TableSchema> = std::sync::LazyLock::new(|| TableSchema {
        name: OBJECT_SPLITS,
        version: 1,
        doc: "One row per object: whether it is held out as novel (never in a train or val scene). Key: object_id, joins objects.",
        schema: Arc::new(Schema::new(vec![
            field(
                "object_id",
                DataType::Utf8,
                false,
                "",
                "joins objects.object_id",
            ),
            field(
                "novel",
                DataType::Boolean,
                false,
                "",
                "held out: appears only in test scenes tagged `novel`",
            ),
        ])),
    });
    TABLE.clone()
}

pub fn splits() -> TableSchema {
    // Built once: every call shares the first one.
    static TABLE: std::sync::LazyLock<TableSchema> = std::sync::LazyLock::new(|| TableSchema {
        name: SPLITS,
        version: 1,
        doc: "One row per scene: its split and tag, written by `scenes` from the `splits` rule (the split must exist before a scene's objects are drawn). Key: scene_id, joins scenes.",
        schema: Arc::new(Schema::new(vec![
            field(
                "scene_id",
                DataType::Utf8,
                false,
                "",
                "joins scenes.scene_id",
            ),
            field(
                "split",
                DataType::Utf8,
                false,
                "",
                "`train`, `val` or `test`",
            ),
            field(
                "tag",
                DataType::Utf8,
                false,
                "",
                "`similar` (only seen objects: every train and val scene, and the similar test scenes) or `novel` (a test scene of held-out objects only)",
            ),
        ])),
    });
    TABLE.clone()
}
