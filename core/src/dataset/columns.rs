//! Parquet files as arrow record batches, and the column shapes LeRobot datasets use: a float
//! per row, or a fixed-size or variable-size list of floats per row (`observation.state`,
//! `action`), and integer index columns.

use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::{Error, Result};

/// Every record batch of the parquet file at `file`. The arrow schema a writer may embed in the
/// file's metadata is not read (the columns' types come from the parquet schema itself): a
/// damaged one made arrow-ipc panic ("Int type with bit width of 94"). Should the parquet or
/// arrow crates still panic on a damaged file, that is an error naming the file.
pub(super) fn read_parquet(file: &Path) -> Result<Vec<RecordBatch>> {
    use parquet::arrow::arrow_reader::ArrowReaderOptions;
    let f = std::fs::File::open(file).map_err(|e| Error::io(file, e))?;
    let read = std::panic::catch_unwind(move || {
        let options = ArrowReaderOptions::new().with_skip_arrow_metadata(true);
        let reader = ParquetRecordBatchReaderBuilder::try_new_with_options(f, options)
            .and_then(ParquetRecordBatchReaderBuilder::<std::fs::File>::build)
            .map_err(|e| format!("not a readable parquet file: {e}"))?;
        reader.map(|b| b.map_err(|e| format!("unreadable rows: {e}"))).collect::<std::result::Result<Vec<_>, _>>()
    });
    match read {
        Ok(r) => r.map_err(|why| Error::bad_file(file, why)),
        Err(_) => Err(Error::bad_file(file, "not a readable parquet file (its reader failed on it)")),
    }
}

/// The column `name` of `batch`; the error names the file and the columns it has.
pub(super) fn column<'a>(batch: &'a RecordBatch, name: &str, file: &Path) -> Result<&'a ArrayRef> {
    batch.column_by_name(name).ok_or_else(|| {
        let have: Vec<_> = batch.schema().fields().iter().map(|f| f.name().clone()).collect();
        Error::bad_file(file, format!("no column '{name}' (columns: {})", have.join(", ")))
    })
}

/// Float values of a primitive array (f32 or f64), or None for another type.
fn floats(a: &dyn Array) -> Option<Vec<f32>> {
    if let Some(p) = a.as_primitive_opt::<Float32Type>() {
        return Some(p.values().to_vec());
    }
    a.as_primitive_opt::<Float64Type>().map(|p| p.values().iter().map(|&v| v as f32).collect())
}

/// The rows of a float or list-of-floats column: (values per row, row-major values). Every row
/// must have the same width and no row may be null.
pub(super) fn float_rows(batch: &RecordBatch, name: &str, file: &Path) -> Result<(usize, Vec<f32>)> {
    let col = column(batch, name, file)?;
    let bad = |why: String| Error::bad_file(file, format!("column '{name}': {why}"));
    if col.null_count() > 0 {
        return Err(bad(format!("{} rows are null", col.null_count())));
    }
    if let Some(v) = floats(col.as_ref()) {
        return Ok((1, v));
    }
    let (width, values) = if let Some(l) = col.as_fixed_size_list_opt() {
        let w = l.value_length() as usize;
        let start = l.offset() * w;
        (w, l.values().slice(start, l.len() * w))
    } else if let Some(l) = col.as_list_opt::<i32>() {
        list_width(l.value_offsets().iter().map(|&o| o as usize), l.len())
            .map_err(bad)?
            .map_or((0, l.values().slice(0, 0)), |(w, first)| (w, l.values().slice(first, l.len() * w)))
    } else if let Some(l) = col.as_list_opt::<i64>() {
        list_width(l.value_offsets().iter().map(|&o| o as usize), l.len())
            .map_err(bad)?
            .map_or((0, l.values().slice(0, 0)), |(w, first)| (w, l.values().slice(first, l.len() * w)))
    } else {
        return Err(bad(format!("type {} is not a float or a list of floats", col.data_type())));
    };
    if values.null_count() > 0 {
        // A null item reads as 0.0 through the values buffer: refused, not zeroed.
        return Err(bad(format!("{} values inside the lists are null", values.null_count())));
    }
    let v = floats(values.as_ref())
        .ok_or_else(|| bad(format!("list items of type {} are not floats", values.data_type())))?;
    Ok((width, v))
}

/// The common width of a variable-size list column's rows and its first offset, or why there is
/// none; None for a column without rows.
fn list_width(
    offsets: impl Iterator<Item = usize>,
    rows: usize,
) -> std::result::Result<Option<(usize, usize)>, String> {
    let offsets: Vec<usize> = offsets.collect();
    if rows == 0 {
        return Ok(None);
    }
    let w = offsets[1] - offsets[0];
    if let Some(i) = offsets.windows(2).position(|p| p[1] - p[0] != w) {
        return Err(format!("row {i} has {} values, row 0 has {w}", offsets[i + 1] - offsets[i]));
    }
    Ok(Some((w, offsets[0])))
}

/// An integer column (int64 or int32) as i64 values.
pub(super) fn int_column(batch: &RecordBatch, name: &str, file: &Path) -> Result<Vec<i64>> {
    let col = column(batch, name, file)?;
    if col.null_count() > 0 {
        return Err(Error::bad_file(file, format!("column '{name}': {} rows are null", col.null_count())));
    }
    if let Some(p) = col.as_primitive_opt::<Int64Type>() {
        return Ok(p.values().to_vec());
    }
    if let Some(p) = col.as_primitive_opt::<Int32Type>() {
        return Ok(p.values().iter().map(|&v| i64::from(v)).collect());
    }
    Err(Error::bad_file(file, format!("column '{name}': type {} is not an integer", col.data_type())))
}

/// A column of lists of strings (LeRobot's `tasks` of each episode), or None where the batch
/// has no such column (or it is of another type); a null row reads as no strings.
pub(super) fn string_lists(batch: &RecordBatch, name: &str) -> Option<Vec<Vec<String>>> {
    let col = batch.column_by_name(name)?;
    let list = col.as_list_opt::<i32>()?;
    (0..list.len())
        .map(|r| {
            if list.is_null(r) {
                return Some(Vec::new());
            }
            let items = list.value(r);
            let strings = items.as_string_opt::<i32>()?;
            Some((0..strings.len()).filter(|&i| !strings.is_null(i)).map(|i| strings.value(i).to_owned()).collect())
        })
        .collect()
}

/// A float column (f32 or f64) as f64 values (timestamps).
pub(super) fn f64_column(batch: &RecordBatch, name: &str, file: &Path) -> Result<Vec<f64>> {
    let col = column(batch, name, file)?;
    if col.null_count() > 0 {
        return Err(Error::bad_file(file, format!("column '{name}': {} rows are null", col.null_count())));
    }
    if let Some(p) = col.as_primitive_opt::<Float64Type>() {
        return Ok(p.values().to_vec());
    }
    if let Some(p) = col.as_primitive_opt::<Float32Type>() {
        return Ok(p.values().iter().map(|&v| f64::from(v)).collect());
    }
    Err(Error::bad_file(file, format!("column '{name}': type {} is not a float", col.data_type())))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use std::sync::Arc;

    use arrow_array::builder::{Float32Builder, ListBuilder};
    use arrow_array::{ArrayRef, Float64Array, RecordBatch};

    #[test]
    fn a_null_inside_a_list_or_a_null_timestamp_is_refused_not_zeroed() {
        let mut list = ListBuilder::new(Float32Builder::new());
        list.values().append_value(1.0);
        list.values().append_null();
        list.append(true);
        list.values().append_value(3.0);
        list.values().append_value(4.0);
        list.append(true);
        let times: ArrayRef = Arc::new(Float64Array::from(vec![Some(0.0), None]));
        let batch =
            RecordBatch::try_from_iter([("action", Arc::new(list.finish()) as ArrayRef), ("t", times)]).unwrap();
        let file = std::path::Path::new("data/file-000.parquet");
        let e = super::float_rows(&batch, "action", file).unwrap_err().to_string();
        assert!(e.contains("file-000.parquet") && e.contains("inside the lists are null"), "{e}");
        let e = super::f64_column(&batch, "t", file).unwrap_err().to_string();
        assert!(e.contains("'t'") && e.contains("null"), "{e}");
    }
}
