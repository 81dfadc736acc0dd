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
    let bytes = normalise(bytes).map_err(mat_err)?;
    // The parser meets hostile input even after the checks of `normalise`; a panic in it
    // must give an error, not end the program.
    let mat = std::panic::catch_unwind(|| MatFile::parse(bytes.as_slice()))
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

/// miMATRIX, a variable.
const MI_MATRIX: u32 = 14;
/// miCOMPRESSED, a zlib stream holding one element.
const MI_COMPRESSED: u32 = 15;
/// miINT32, the type of a variable's dimensions.
const MI_INT32: u32 = 5;

/// The file as the parser should see it: the header, then every variable uncompressed, each
/// checked. The parser trusts the sizes in a file (a size near 2^32 overflows its padding
/// sums, a product of dimensions overflows i32), prints zlib errors instead of returning
/// them, prints a line for every element that is not a variable, and drops a truncated last
/// element silently, so that the user would be told a variable is missing rather than that
/// the file is cut short. Here every part of every variable must fit in it, the dimensions'
/// product in i32, and elements that are not variables are left out.
fn normalise(bytes: &[u8]) -> Result<Vec<u8>, String> {
    let little = match bytes.get(126..128) {
        Some(b"IM") => true,
        Some(b"MI") => false,
        _ => return Err("not a level-5 MAT file (no MATLAB header)".into()),
    };
    let word = |b: &[u8], at: usize| -> Option<u32> {
        let w: [u8; 4] = b.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(if little {
            u32::from_le_bytes(w)
        } else {
            u32::from_be_bytes(w)
        })
    };
    let mut out = bytes[..128].to_vec();
    let mut at = 128;
    while at < bytes.len() {
        let (Some(kind), Some(size)) = (word(bytes, at), word(bytes, at + 4)) else {
            return Err(format!("the file is truncated at byte {at}"));
        };
        if kind >> 16 != 0 {
            // A small element (its size in the upper half, 4 bytes of data): not a variable.
            at += 8;
            continue;
        }
        let size = size as usize;
        let Some(body) = bytes.get(at + 8..at + 8 + size) else {
            return Err(format!(
                "the file is truncated: the element at byte {at} needs {size} bytes, {} remain",
                bytes.len() - (at + 8).min(bytes.len())
            ));
        };
        match kind {
            MI_MATRIX => push_variable(&mut out, &bytes[at..at + 8], body, at, word)?,
            MI_COMPRESSED => {
                let mut inner = Vec::new();
                libflate::zlib::Decoder::new(body)
                    .and_then(|mut d| std::io::Read::read_to_end(&mut d, &mut inner))
                    .map_err(|e| format!("the compressed element at byte {at} is corrupt: {e}"))?;
                let (Some(kind), Some(size)) = (word(&inner, 0), word(&inner, 4)) else {
                    return Err(format!("the compressed element at byte {at} is empty"));
                };
                if kind == MI_MATRIX {
                    let Some(body) = inner.get(8..8 + size as usize) else {
                        return Err(format!(
                            "the compressed element at byte {at} is truncated inside: its \
                             variable needs {size} bytes, {} remain",
                            inner.len() - 8
                        ));
                    };
                    push_variable(&mut out, &inner[..8], body, at, word)?;
                }
            }
            _ => {}
        }
        // Compressed elements are not padded; others end on an 8-byte boundary.
        at += 8 + if kind == MI_COMPRESSED {
            size
        } else {
            size.next_multiple_of(8)
        };
    }
    Ok(out)
}

/// Checks the parts of the variable (miMATRIX) `body`, found at byte `at` of the file, and
/// appends it to `out` with its `tag`, padded to 8 bytes: every part must fit in it, and its
/// dimensions (the second part) must have a product that fits in i32.
fn push_variable(
    out: &mut Vec<u8>,
    tag: &[u8],
    body: &[u8],
    at: usize,
    word: impl Fn(&[u8], usize) -> Option<u32>,
) -> Result<(), String> {
    let mut part = 0;
    let mut i = 0;
    // A tail too short for a tag is left to the parser, which refuses what it cannot read.
    while let (Some(kind), Some(size)) = (word(body, i), word(body, i + 4)) {
        if kind >> 16 != 0 {
            // A small part: tag and up to 4 bytes of data in 8 bytes.
            (part, i) = (part + 1, i + 8);
            continue;
        }
        let size = size as usize;
        let Some(data) = body.get(i + 8..i + 8 + size) else {
            return Err(format!(
                "the variable at byte {at} is corrupt: its part {} needs {size} bytes, {} remain",
                part + 1,
                body.len() - (i + 8)
            ));
        };
        if part == 1 && kind == MI_INT32 {
            let product = data
                .chunks_exact(4)
                .try_fold(1i32, |p, d| p.checked_mul(word(d, 0)? as i32));
            if product.is_none() {
                return Err(format!(
                    "the variable at byte {at} is corrupt: its dimensions have more than \
                     2^31 elements"
                ));
            }
        }
        (part, i) = (part + 1, i + 8 + size.next_multiple_of(8));
    }
    out.extend_from_slice(tag);
    out.extend_from_slice(body);
    out.resize(out.len().next_multiple_of(8), 0);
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
