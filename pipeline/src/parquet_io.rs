//! Parquet encoding of shard tables: ZSTD, deterministic bytes, provenance in the footer.

use arrow_array::RecordBatch;
use bytes::Bytes;
use graspforge_schemas::TableSchema;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use crate::error::{PipelineError, Result};

/// Footer metadata keys.
pub const META_STAGE: &str = "graspforge.stage";
pub const META_TABLE: &str = "graspforge.table";
pub const META_SCHEMA_VERSION: &str = "graspforge.schema_version";
pub const META_SHARD_KEY: &str = "graspforge.shard_key";
pub const META_SHARD_ID: &str = "graspforge.shard_id";

/// Layout settings: they change file bytes but not contents, and are not in the key.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub row_group_rows: usize,
    pub zstd_level: i32,
}

impl Default for Layout {
    fn default() -> Self {
        Layout {
            row_group_rows: 64 * 1024,
            zstd_level: 3,
        }
    }
}

pub struct FileMeta<'a> {
    pub stage: &'a str,
    pub shard_id: &'a str,
    pub shard_key: &'a str,
}

/// Encode `batches` (which must have exactly the table's schema) into one Parquet file.
pub fn encode(
    table: &TableSchema,
    batches: &[RecordBatch],
    meta: &FileMeta,
    layout: Layout,
) -> Result<Bytes> {
    let enc = |m: String| PipelineError::Encode {
        table: table.name.to_string(),
        message: m,
    };
    for b in batches {
        if b.schema().fields() != table.schema.fields() {
            return Err(enc(format!(
                "batch schema differs from the declared schema (v{}):\n  got      {:?}\n  declared {:?}",
                table.version,
                b.schema().fields(),
                table.schema.fields()
            )));
        }
    }
    let kv = vec![
        KeyValue::new(META_STAGE.into(), meta.stage.to_string()),
        KeyValue::new(META_TABLE.into(), table.name.to_string()),
        KeyValue::new(META_SCHEMA_VERSION.into(), table.version.to_string()),
        KeyValue::new(META_SHARD_KEY.into(), meta.shard_key.to_string()),
        KeyValue::new(META_SHARD_ID.into(), meta.shard_id.to_string()),
    ];
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(layout.zstd_level).map_err(|e| enc(e.to_string()))?,
        ))
        .set_max_row_group_row_count(Some(layout.row_group_rows.max(1)))
        .set_created_by(format!("graspforge {}", env!("CARGO_PKG_VERSION")))
        .set_key_value_metadata(Some(kv))
        .build();
    let mut buf = Vec::new();
    let mut w = ArrowWriter::try_new(&mut buf, table.schema.clone(), Some(props))
        .map_err(|e| enc(e.to_string()))?;
    for b in batches {
        w.write(b).map_err(|e| enc(e.to_string()))?;
    }
    w.close().map_err(|e| enc(e.to_string()))?;
    Ok(Bytes::from(buf))
}

/// Decode a whole Parquet file; `path` names it in errors.
pub fn decode(path: &str, data: Bytes) -> Result<Vec<RecordBatch>> {
    let corrupt = |m: String| PipelineError::Corrupt {
        path: path.to_string(),
        message: m,
    };
    let reader = ParquetRecordBatchReaderBuilder::try_new(data)
        .map_err(|e| corrupt(e.to_string()))?
        .build()
        .map_err(|e| corrupt(e.to_string()))?;
    reader
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| corrupt(e.to_string()))
}
