//! Building the Arrow columns the stages' tables use (non-null `item` fields, as the schemas
//! declare).

use std::sync::Arc;

use arrow_array::ArrayRef;
use arrow_array::builder::{FixedSizeListBuilder, Float64Builder, ListBuilder, PrimitiveBuilder};
use arrow_array::types::ArrowPrimitiveType;
use arrow_schema::{DataType, Field};

/// A fixed-size list column of f64 (vectors, quaternions, matrices); None rows are null.
pub fn fixed_f64<'a>(rows: impl Iterator<Item = Option<&'a [f64]>>, n: i32) -> ArrayRef {
    let mut b = FixedSizeListBuilder::new(Float64Builder::new(), n)
        .with_field(Arc::new(Field::new("item", DataType::Float64, false)));
    for r in rows {
        match r {
            Some(v) => {
                b.values().append_slice(v);
                b.append(true);
            }
            None => {
                for _ in 0..n {
                    b.values().append_value(0.0);
                }
                b.append(false);
            }
        }
    }
    Arc::new(b.finish())
}

/// A fixed-size list column of f32 (vectors, quaternions), no nulls.
pub fn fixed_f32<'a>(rows: impl Iterator<Item = &'a [f32]>, n: i32) -> ArrayRef {
    let mut b = FixedSizeListBuilder::new(arrow_array::builder::Float32Builder::new(), n)
        .with_field(Arc::new(Field::new("item", DataType::Float32, false)));
    for r in rows {
        b.values().append_slice(r);
        b.append(true);
    }
    Arc::new(b.finish())
}

/// A list column, one row per element of `rows`.
pub fn lists<'a, T: ArrowPrimitiveType>(rows: impl Iterator<Item = &'a [T::Native]>) -> ArrayRef
where
    T::Native: 'a,
{
    let mut b = ListBuilder::new(PrimitiveBuilder::<T>::new()).with_field(Arc::new(Field::new(
        "item",
        T::DATA_TYPE,
        false,
    )));
    for r in rows {
        b.values().append_slice(r);
        b.append(true);
    }
    Arc::new(b.finish())
}

/// A list column of flattened triples (vertices, triangles), one row per element of `rows`.
pub fn triple_lists<'a, T: ArrowPrimitiveType>(
    rows: impl Iterator<Item = &'a [[T::Native; 3]]>,
) -> ArrayRef
where
    T::Native: 'a,
{
    lists::<T>(rows.map(|r| r.as_flattened()))
}
