//! MATLAB level-5 .mat files (`save -v7` and older), read with the matfile crate. Variables
//! play the part of columns: each is a real numeric vector, chosen by name like a header.

use crate::error::{IoError, Place, RowKind};
use crate::select::{channel, choose, finish, Heading, Loaded, Picked, ReadOptions, TimeData};
use matfile::{Array, MatFile, NumericData};
use std::path::Path;

/// Reads the variables chosen by `opts` (by default `u*` inputs, `y*` outputs, time `t`)
/// from the bytes of a file; `path` names it in errors.
pub(crate) fn read(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<Loaded, IoError> {
    let mat_err = |reason: String| IoError::Mat {
        file: path.to_path_buf(),
        reason,
    };
    if bytes.is_empty() {
        return Err(IoError::Empty {
            file: path.to_path_buf(),
        });
    }
    if bytes.get(512..516) == Some(b"\x89HDF") {
        return Err(mat_err(
            "this is a v7.3 (HDF5) file, which is not supported; save it with `save -v7`".into(),
        ));
    }
    check_complete(bytes).map_err(mat_err)?;
    // The parser trusts sizes in the file (a product of dimensions can overflow); a corrupt
    // file must give an error, not end the program.
    let mat = std::panic::catch_unwind(|| MatFile::parse(bytes))
        .map_err(|_| mat_err("the file is corrupt (the parser failed)".into()))?
        .map_err(|e| mat_err(format!("not a readable level-5 MAT file: {e}")))?;

    let arrays = mat.arrays();
    let headings: Vec<Heading> = arrays.iter().map(|a| Heading::parse(a.name())).collect();
    let chosen = choose(path, Some(&headings), arrays.len(), opts).map_err(|e| match e {
        IoError::UnknownColumn {
            file,
            name,
            available,
        } => IoError::UnknownVariable {
            file,
            name,
            available,
        },
        other => other,
    })?;
    let vector = |i: usize| vector(path, &arrays[i]);
    let time = match chosen.time {
        Some(i) => Some(TimeData {
            values: vector(i)?,
            column: None,
            header: Some(arrays[i].name().to_string()),
        }),
        None => None,
    };
    let channels = |vars: &[usize], role: char| {
        vars.iter()
            .enumerate()
            .map(|(k, &i)| Ok(channel(Some(&headings), i, role, k, vars.len(), vector(i)?)))
            .collect::<Result<Vec<_>, IoError>>()
    };
    let inputs = channels(&chosen.inputs, 'u')?;
    let outputs = channels(&chosen.outputs, 'y')?;
    let len = time.as_ref().map_or(0, |t| t.values.len());
    let picked = Picked {
        kind: RowKind::Element,
        lines: (1..=len).collect(),
        time,
        inputs,
        outputs,
        notes: chosen.notes,
    };
    finish(path, picked, opts)
}

/// Walks the top-level elements, because the parser silently drops a truncated last one and
/// the user would then be told a variable is missing rather than that the file is cut short.
fn check_complete(bytes: &[u8]) -> Result<(), String> {
    let little = match bytes.get(126..128) {
        Some(b"IM") => true,
        Some(b"MI") => false,
        _ => return Err("not a level-5 MAT file (no MATLAB header)".into()),
    };
    let word = |at: usize| -> Option<u64> {
        let b: [u8; 4] = bytes.get(at..at + 4)?.try_into().ok()?;
        Some(
            if little {
                u32::from_le_bytes(b)
            } else {
                u32::from_be_bytes(b)
            }
            .into(),
        )
    };
    let len = bytes.len() as u64;
    let mut at = 128u64;
    while at < len {
        let (Some(kind), Some(size)) = (word(at as usize), word(at as usize + 4)) else {
            return Err(format!("the file is truncated at byte {at}"));
        };
        if at + 8 + size > len {
            return Err(format!(
                "the file is truncated: the element at byte {at} needs {size} bytes, {} remain",
                len - (at + 8).min(len)
            ));
        }
        // Compressed elements (type 15) are not padded; others end on an 8-byte boundary.
        let padded = if kind == 15 {
            size
        } else {
            size.div_ceil(8) * 8
        };
        at += 8 + padded;
    }
    Ok(())
}

/// A real vector (1-by-n or n-by-1) as finite f64 samples.
fn vector(path: &Path, array: &Array) -> Result<Vec<f64>, IoError> {
    let name = array.name();
    let mat_err = |reason: String| IoError::Mat {
        file: path.to_path_buf(),
        reason,
    };
    let size = array.size();
    if size.len() != 2 || size.iter().filter(|&&d| d != 1).count() > 1 {
        let dims: Vec<String> = size.iter().map(usize::to_string).collect();
        return Err(mat_err(format!(
            "variable `{name}` is {}, not a vector",
            dims.join("x")
        )));
    }
    let values: Vec<f64> = match array.data() {
        NumericData::Double { real, imag: None } => real.clone(),
        NumericData::Single { real, imag: None } => real.iter().map(|&v| v.into()).collect(),
        NumericData::Int8 { real, imag: None } => real.iter().map(|&v| v.into()).collect(),
        NumericData::UInt8 { real, imag: None } => real.iter().map(|&v| v.into()).collect(),
        NumericData::Int16 { real, imag: None } => real.iter().map(|&v| v.into()).collect(),
        NumericData::UInt16 { real, imag: None } => real.iter().map(|&v| v.into()).collect(),
        NumericData::Int32 { real, imag: None } => real.iter().map(|&v| v.into()).collect(),
        NumericData::UInt32 { real, imag: None } => real.iter().map(|&v| v.into()).collect(),
        NumericData::Int64 { real, imag: None } => real.iter().map(|&v| v as f64).collect(),
        NumericData::UInt64 { real, imag: None } => real.iter().map(|&v| v as f64).collect(),
        _ => return Err(mat_err(format!("variable `{name}` is complex, not real"))),
    };
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(IoError::NotFinite {
            file: path.to_path_buf(),
            place: Place {
                kind: RowKind::Element,
                row: i + 1,
                column: None,
                header: Some(name.to_string()),
            },
            text: values[i].to_string(),
        });
    }
    Ok(values)
}
