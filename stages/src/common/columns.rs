//! Reading rows of upstream tables: typed access to a record batch's columns by name. A
//! missing or mistyped column is an error naming the table and column.

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, UInt8Type, UInt32Type, UInt64Type};
use arrow_array::{Array, RecordBatch};
use graspforge_pipeline::StageError;

pub struct Rows<'a> {
    pub table: &'a str,
    pub batch: &'a RecordBatch,
}

impl<'a> Rows<'a> {
    pub fn new(table: &'a str, batch: &'a RecordBatch) -> Self {
        Rows { table, batch }
    }
    pub fn len(&self) -> usize {
        self.batch.num_rows()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn col(&self, name: &str) -> Result<&'a dyn Array, StageError> {
        self.batch
            .column_by_name(name)
            .map(|c| c.as_ref())
            .ok_or_else(|| StageError::new(format!("table {}: no column {name}", self.table)))
    }
    fn bad(&self, name: &str) -> StageError {
        StageError::new(format!(
            "table {}: column {name} has an unexpected type",
            self.table
        ))
    }
    pub fn str(&self, name: &str, i: usize) -> Result<String, StageError> {
        let c = self.col(name)?;
        let a = c.as_string_opt::<i32>().ok_or_else(|| self.bad(name))?;
        Ok(a.value(i).to_string())
    }
    pub fn opt_str(&self, name: &str, i: usize) -> Result<Option<String>, StageError> {
        let c = self.col(name)?;
        let a = c.as_string_opt::<i32>().ok_or_else(|| self.bad(name))?;
        Ok(if a.is_null(i) {
            None
        } else {
            Some(a.value(i).to_string())
        })
    }
    pub fn f64(&self, name: &str, i: usize) -> Result<f64, StageError> {
        Ok(self
            .col(name)?
            .as_primitive_opt::<Float64Type>()
            .ok_or_else(|| self.bad(name))?
            .value(i))
    }
    pub fn u32(&self, name: &str, i: usize) -> Result<u32, StageError> {
        Ok(self
            .col(name)?
            .as_primitive_opt::<UInt32Type>()
            .ok_or_else(|| self.bad(name))?
            .value(i))
    }
    pub fn u8(&self, name: &str, i: usize) -> Result<u8, StageError> {
        Ok(self
            .col(name)?
            .as_primitive_opt::<UInt8Type>()
            .ok_or_else(|| self.bad(name))?
            .value(i))
    }
    /// A fixed-size list of f32 (candidate positions, orientations).
    pub fn f32s(&self, name: &str, i: usize) -> Result<Vec<f32>, StageError> {
        let c = self.col(name)?;
        let a = c.as_fixed_size_list_opt().ok_or_else(|| self.bad(name))?;
        let v = a.value(i);
        Ok(v.as_primitive_opt::<Float32Type>()
            .ok_or_else(|| self.bad(name))?
            .values()
            .to_vec())
    }
    pub fn u64(&self, name: &str, i: usize) -> Result<u64, StageError> {
        Ok(self
            .col(name)?
            .as_primitive_opt::<UInt64Type>()
            .ok_or_else(|| self.bad(name))?
            .value(i))
    }
    pub fn bool(&self, name: &str, i: usize) -> Result<bool, StageError> {
        Ok(self
            .col(name)?
            .as_boolean_opt()
            .ok_or_else(|| self.bad(name))?
            .value(i))
    }
    /// A boolean that may be null (None: not known).
    pub fn opt_bool(&self, name: &str, i: usize) -> Result<Option<bool>, StageError> {
        let a = self
            .col(name)?
            .as_boolean_opt()
            .ok_or_else(|| self.bad(name))?;
        Ok((!a.is_null(i)).then(|| a.value(i)))
    }
    /// A primitive that may be null (None: not known).
    fn opt<T: arrow_array::ArrowPrimitiveType>(
        &self,
        name: &str,
        i: usize,
    ) -> Result<Option<T::Native>, StageError> {
        let a = self
            .col(name)?
            .as_primitive_opt::<T>()
            .ok_or_else(|| self.bad(name))?;
        Ok((!a.is_null(i)).then(|| a.value(i)))
    }
    pub fn opt_f64(&self, name: &str, i: usize) -> Result<Option<f64>, StageError> {
        self.opt::<Float64Type>(name, i)
    }
    pub fn opt_f32(&self, name: &str, i: usize) -> Result<Option<f32>, StageError> {
        self.opt::<Float32Type>(name, i)
    }
    pub fn opt_u8(&self, name: &str, i: usize) -> Result<Option<u8>, StageError> {
        self.opt::<UInt8Type>(name, i)
    }
    pub fn u16(&self, name: &str, i: usize) -> Result<u16, StageError> {
        Ok(self
            .col(name)?
            .as_primitive_opt::<arrow_array::types::UInt16Type>()
            .ok_or_else(|| self.bad(name))?
            .value(i))
    }
    /// A fixed-size list of f64 (vectors, quaternions, matrices); None where null.
    pub fn f64s(&self, name: &str, i: usize) -> Result<Option<Vec<f64>>, StageError> {
        let c = self.col(name)?;
        let a = c.as_fixed_size_list_opt().ok_or_else(|| self.bad(name))?;
        if a.is_null(i) {
            return Ok(None);
        }
        let v = a.value(i);
        let v = v
            .as_primitive_opt::<Float64Type>()
            .ok_or_else(|| self.bad(name))?;
        Ok(Some(v.values().to_vec()))
    }
    pub fn f32_list(&self, name: &str, i: usize) -> Result<Vec<f32>, StageError> {
        let c = self.col(name)?;
        let a = c.as_list_opt::<i32>().ok_or_else(|| self.bad(name))?;
        let v = a.value(i);
        Ok(v.as_primitive_opt::<Float32Type>()
            .ok_or_else(|| self.bad(name))?
            .values()
            .to_vec())
    }
    pub fn u32_list(&self, name: &str, i: usize) -> Result<Vec<u32>, StageError> {
        let c = self.col(name)?;
        let a = c.as_list_opt::<i32>().ok_or_else(|| self.bad(name))?;
        let v = a.value(i);
        Ok(v.as_primitive_opt::<UInt32Type>()
            .ok_or_else(|| self.bad(name))?
            .values()
            .to_vec())
    }
}
