//! Parquet tables through Arrow: reading the columns a LeRobotDataset's files hold, with errors
//! that name the file and the column, and writing them (snappy, as LeRobot does).

use anyhow::{bail, Context, Result};
use arrow::array::{Array, ArrayRef, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float32Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::path::Path;

/// Every row of a parquet file, as Arrow record batches.
pub fn read(path: &Path) -> Result<Vec<RecordBatch>> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let not_parquet = || {
        format!(
            "{}: not a readable parquet file (truncated or corrupt?)",
            path.display()
        )
    };
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .with_context(not_parquet)?
        .build()
        .with_context(not_parquet)?;
    reader
        .collect::<Result<Vec<_>, _>>()
        .with_context(not_parquet)
}

/// Column `name` of `batch`, or an error naming the file and the columns it has.
pub fn column<'a>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a ArrayRef> {
    batch.column_by_name(name).with_context(|| {
        let names: Vec<String> = (batch.schema().fields().iter())
            .map(|f| f.name().clone())
            .collect();
        format!(
            "{}: no column `{name}` (it has {})",
            path.display(),
            names.join(", ")
        )
    })
}

fn refuse_nulls(array: &dyn Array, name: &str, path: &Path) -> Result<()> {
    if array.null_count() > 0 {
        bail!(
            "{}: column `{name}` has {} missing values",
            path.display(),
            array.null_count()
        );
    }
    Ok(())
}

/// An integer column as i64 values.
pub fn integers(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<i64>> {
    let array = column(batch, name, path)?;
    refuse_nulls(array, name, path)?;
    if !array.data_type().is_integer() {
        bail!(
            "{}: column `{name}` is {}, expected integers",
            path.display(),
            array.data_type()
        );
    }
    let array = arrow::compute::cast(array, &DataType::Int64)?;
    Ok(array.as_primitive::<Int64Type>().values().to_vec())
}

/// A floating-point column as f64 values.
pub fn floats(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<f64>> {
    let array = column(batch, name, path)?;
    refuse_nulls(array, name, path)?;
    if !array.data_type().is_floating() {
        bail!(
            "{}: column `{name}` is {}, expected floats",
            path.display(),
            array.data_type()
        );
    }
    let array = arrow::compute::cast(array, &DataType::Float64)?;
    Ok(array
        .as_primitive::<arrow::datatypes::Float64Type>()
        .values()
        .to_vec())
}

/// A string column (Utf8, LargeUtf8 or a string view, as pandas and pyarrow versions write).
pub fn strings(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<String>> {
    let array = column(batch, name, path)?;
    refuse_nulls(array, name, path)?;
    let utf8 = arrow::compute::cast(array, &DataType::Utf8).with_context(|| {
        format!(
            "{}: column `{name}` is {}, expected strings",
            path.display(),
            array.data_type()
        )
    })?;
    Ok(utf8
        .as_string::<i32>()
        .iter()
        .map(|s| s.unwrap_or_default().to_string())
        .collect())
}

/// A boolean (or 0/1 integer) column.
pub fn booleans(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<bool>> {
    let array = column(batch, name, path)?;
    refuse_nulls(array, name, path)?;
    match array.data_type() {
        DataType::Boolean => Ok(array.as_boolean().iter().map(|b| b == Some(true)).collect()),
        t if t.is_integer() => Ok(integers(batch, name, path)?
            .iter()
            .map(|&v| v != 0)
            .collect()),
        t => bail!(
            "{}: column `{name}` is {t}, expected booleans",
            path.display()
        ),
    }
}

/// A column of float vectors of `width` (a list, large list or fixed-size list of floats per row,
/// or a plain float column for width 1), flattened row after row as f32.
pub fn vectors(batch: &RecordBatch, name: &str, width: usize, path: &Path) -> Result<Vec<f32>> {
    let array = column(batch, name, path)?;
    refuse_nulls(array, name, path)?;
    let wrong = |what: &str| -> anyhow::Error {
        anyhow::anyhow!(
            "{}: column `{name}` is {}, expected {what}",
            path.display(),
            array.data_type()
        )
    };
    let (values, lengths): (ArrayRef, Vec<usize>) = match array.data_type() {
        DataType::FixedSizeList(_, n) => {
            let list = array.as_fixed_size_list();
            (
                list.values()
                    .slice(list.offset() * *n as usize, list.len() * *n as usize),
                vec![*n as usize; list.len()],
            )
        }
        DataType::List(_) => {
            let list = array.as_list::<i32>();
            let offsets = list.value_offsets();
            let first = offsets[0] as usize;
            let last = offsets[list.len()] as usize;
            let lengths = offsets.windows(2).map(|w| (w[1] - w[0]) as usize).collect();
            (list.values().slice(first, last - first), lengths)
        }
        DataType::LargeList(_) => {
            let list = array.as_list::<i64>();
            let offsets = list.value_offsets();
            let first = offsets[0] as usize;
            let last = offsets[list.len()] as usize;
            let lengths = offsets.windows(2).map(|w| (w[1] - w[0]) as usize).collect();
            (list.values().slice(first, last - first), lengths)
        }
        t if t.is_floating() && width == 1 => (array.clone(), vec![1; array.len()]),
        _ => return Err(wrong(&format!("a list of {width} floats per row"))),
    };
    if !values.data_type().is_floating() {
        return Err(wrong("a list of floats"));
    }
    if let Some(bad) = lengths.iter().position(|&l| l != width) {
        bail!(
            "{}: column `{name}`, row {bad}: {} values, expected {width}",
            path.display(),
            lengths[bad]
        );
    }
    refuse_nulls(&values, name, path)?;
    let values = arrow::compute::cast(&values, &DataType::Float32)?;
    Ok(values.as_primitive::<Float32Type>().values().to_vec())
}

/// Writes `batch` to `path` (snappy, as LeRobot writes), atomically.
pub fn write(path: &Path, batch: &RecordBatch) -> Result<()> {
    let mut bytes = Vec::new();
    let properties = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let mut writer = ArrowWriter::try_new(&mut bytes, batch.schema(), Some(properties))?;
    writer.write(batch)?;
    writer.close()?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    crate::atomic_file::write_atomic(path, &bytes)
}
