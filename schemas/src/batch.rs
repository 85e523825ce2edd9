//! Batches built by column name against a table's one declaration, so that two columns of
//! the same type cannot be swapped silently and a missing, extra or mistyped column fails with
//! the table's and the column's name.
//!
//! ```ignore
//! let b = BatchBuilder::new(&simulations())
//!     .col("scene_id", StringArray::from(vec!["s0"; n]))?
//!     // ... every other column, in any order
//!     .finish()?;
//! ```

use std::sync::Arc;

use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::ArrowError;

use crate::TableSchema;

/// Why a batch could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("table `{table}` has no column `{column}`")]
    UnknownColumn { table: &'static str, column: String },
    #[error("table `{table}`: column `{column}` given twice")]
    Duplicate { table: &'static str, column: String },
    #[error("table `{table}`: column `{column}` is {expected}, was given {found}")]
    WrongType {
        table: &'static str,
        column: String,
        expected: String,
        found: String,
    },
    #[error("table `{table}`: column `{column}` is not nullable and has {nulls} nulls")]
    Nulls {
        table: &'static str,
        column: String,
        nulls: usize,
    },
    #[error("table `{table}`: column `{column}` was not given")]
    MissingColumn { table: &'static str, column: String },
    #[error("table `{table}`: {source}")]
    Arrow {
        table: &'static str,
        #[source]
        source: ArrowError,
    },
}

/// Collects a table's columns by name; `finish` orders them as the declaration does.
pub struct BatchBuilder<'a> {
    table: &'a TableSchema,
    cols: Vec<Option<ArrayRef>>,
}

impl<'a> BatchBuilder<'a> {
    pub fn new(table: &'a TableSchema) -> Self {
        BatchBuilder {
            table,
            cols: vec![None; table.schema.fields().len()],
        }
    }

    /// Column `name` from a typed array.
    pub fn col<A: Array + 'static>(self, name: &str, a: A) -> Result<Self, BatchError> {
        self.array(name, Arc::new(a))
    }

    /// Column `name` from an array already behind an `Arc`.
    pub fn array(mut self, name: &str, a: ArrayRef) -> Result<Self, BatchError> {
        let table = self.table.name;
        let column = || name.to_string();
        let (i, f) =
            self.table
                .schema
                .column_with_name(name)
                .ok_or_else(|| BatchError::UnknownColumn {
                    table,
                    column: column(),
                })?;
        if f.data_type() != a.data_type() {
            return Err(BatchError::WrongType {
                table,
                column: column(),
                expected: f.data_type().to_string(),
                found: a.data_type().to_string(),
            });
        }
        if !f.is_nullable() && a.null_count() > 0 {
            return Err(BatchError::Nulls {
                table,
                column: column(),
                nulls: a.null_count(),
            });
        }
        if self.cols[i].replace(a).is_some() {
            return Err(BatchError::Duplicate {
                table,
                column: column(),
            });
        }
        Ok(self)
    }

    /// The batch, once every column was given (and all have one length).
    pub fn finish(self) -> Result<RecordBatch, BatchError> {
        let table = self.table.name;
        let fields = self.table.schema.fields();
        let cols = self
            .cols
            .into_iter()
            .zip(fields.iter())
            .map(|(c, f)| {
                c.ok_or_else(|| BatchError::MissingColumn {
                    table,
                    column: f.name().clone(),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        RecordBatch::try_new(self.table.schema.clone(), cols)
            .map_err(|source| BatchError::Arrow { table, source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::{Float32Array, StringArray, UInt32Array};
    use arrow_schema::{DataType, Field, Schema};

    fn table() -> TableSchema {
        TableSchema {
            name: "t",
            version: 1,
            doc: "a test table",
            schema: Arc::new(Schema::new(vec![
                Field::new("id", DataType::UInt32, false),
                Field::new("width", DataType::Float32, true),
                Field::new("depth", DataType::Float32, true),
            ])),
        }
    }

    fn full(t: &TableSchema) -> Result<RecordBatch, BatchError> {
        BatchBuilder::new(t)
            .col("depth", Float32Array::from(vec![2.0]))?
            .col("id", UInt32Array::from(vec![7]))?
            .col("width", Float32Array::from(vec![1.0]))?
            .finish()
    }

    #[test]
    fn columns_land_by_name_whatever_the_order() {
        let t = table();
        let b = full(&t).unwrap();
        let f = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_any()
                .downcast_ref::<Float32Array>()
                .unwrap()
                .value(0)
        };
        assert_eq!((f("width"), f("depth")), (1.0, 2.0));
        assert_eq!(b.schema(), t.schema);
    }

    #[test]
    fn a_missing_extra_mistyped_or_repeated_column_names_table_and_column() {
        let t = table();
        let missing = BatchBuilder::new(&t)
            .col("id", UInt32Array::from(vec![7]))
            .and_then(|b| b.col("width", Float32Array::from(vec![1.0])))
            .and_then(|b| b.finish())
            .unwrap_err();
        assert!(
            matches!(&missing, BatchError::MissingColumn { table: "t", column } if column == "depth")
        );
        assert_eq!(
            missing.to_string(),
            "table `t`: column `depth` was not given"
        );
        let extra = BatchBuilder::new(&t)
            .col("height", Float32Array::from(vec![1.0]))
            .err()
            .unwrap();
        assert_eq!(extra.to_string(), "table `t` has no column `height`");
        let wrong = BatchBuilder::new(&t)
            .col("width", StringArray::from(vec!["1"]))
            .err()
            .unwrap();
        assert_eq!(
            wrong.to_string(),
            "table `t`: column `width` is Float32, was given Utf8"
        );
        let twice = BatchBuilder::new(&t)
            .col("id", UInt32Array::from(vec![7]))
            .and_then(|b| b.col("id", UInt32Array::from(vec![8])))
            .err()
            .unwrap();
        assert!(matches!(twice, BatchError::Duplicate { .. }));
        let nulls = BatchBuilder::new(&t)
            .col("id", UInt32Array::from(vec![None]))
            .err()
            .unwrap();
        assert!(matches!(nulls, BatchError::Nulls { nulls: 1, .. }));
        let short = BatchBuilder::new(&t)
            .col("id", UInt32Array::from(vec![7, 8]))
            .and_then(|b| b.col("width", Float32Array::from(vec![1.0])))
            .and_then(|b| b.col("depth", Float32Array::from(vec![1.0])))
            .and_then(|b| b.finish())
            .unwrap_err();
        assert!(matches!(short, BatchError::Arrow { table: "t", .. }));
    }
}
