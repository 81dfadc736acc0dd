//! Model structures: which past inputs and outputs form the network's regressor.

use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The four structures of the thesis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StructureKind {
    /// Static feedforward: y(n) = f(u(n)).
    Ff,
    /// Focused time-delay: y(n) = f(u(n - d) for d in the input lags).
    Ftdnn,
    /// NARX, parallel: the model's own past outputs are fed back.
    Narx,
    /// NARX, series-parallel: the measured past outputs are fed in.
    NarxSp,
}

impl StructureKind {
    /// The short name (`ff`, `ftdnn`, `narx`, `narx-sp`), as [`FromStr`] parses it back.
    pub fn name(self) -> &'static str {
        match self {
            StructureKind::Ff => "ff",
            StructureKind::Ftdnn => "ftdnn",
            StructureKind::Narx => "narx",
            StructureKind::NarxSp => "narx-sp",
        }
    }

    /// Whether past outputs enter the regressor.
    pub fn has_output_feedback(self) -> bool {
        matches!(self, StructureKind::Narx | StructureKind::NarxSp)
    }
}

impl fmt::Display for StructureKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for StructureKind {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "ff" | "feedforward" => Ok(StructureKind::Ff),
            "ftdnn" | "tdnn" => Ok(StructureKind::Ftdnn),
            "narx" => Ok(StructureKind::Narx),
            "narx-sp" | "narxsp" | "narx_sp" => Ok(StructureKind::NarxSp),
            other => Err(CoreError::setting(
                "structure",
                format!("unknown structure `{other}`; choose ff, ftdnn, narx, narx-sp, hybrid or neural-ss"),
            )),
        }
    }
}

/// Longest lag accepted: 10 s at the thesis's 2500 Hz, far beyond any useful model.
pub const MAX_LAG: usize = 25_000;

/// Parses delays as a count or a list. A count `d` means lags `0..=d` for inputs (MATLAB's
/// `0:d`) and `1..=d` for outputs; a list is comma-separated lags or inclusive ranges
/// `a:b`, e.g. `1,3,5` or `0:4`. `field` names the setting in errors.
pub fn parse_lags(text: &str, field: &str, is_output: bool) -> Result<Vec<usize>> {
    let text_t = text.trim();
    // A list names the whole text before the part at fault; a single value names itself.
    let bad = |why: String| {
        let reason = if text_t.contains([',', ':']) {
            format!("`{text}`: {why}")
        } else {
            why
        };
        CoreError::setting(field, reason)
    };
    let parse_one = |s: &str| -> Result<usize> {
        let s = s.trim();
        if s.starts_with('-') {
            return Err(bad(format!("delays cannot be negative (`{s}`)")));
        }
        let v: usize = s
            .parse()
            .map_err(|_| bad(format!("`{s}` is not a non-negative whole number")))?;
        if v > MAX_LAG {
            return Err(bad(format!(
                "delay {v} exceeds the limit of {MAX_LAG} samples"
            )));
        }
        Ok(v)
    };
    let mut lags = Vec::new();
    let is_count = !text_t.contains(',') && !text_t.contains(':');
    if is_count {
        let d = parse_one(text_t)?;
        lags.extend(if is_output { 1..=d } else { 0..=d });
    } else {
        for part in text_t.split(',') {
            match part.split_once(':') {
                Some((a, b)) => {
                    let (a, b) = (parse_one(a)?, parse_one(b)?);
                    if a > b {
                        return Err(bad(format!("range {a}:{b} runs backwards")));
                    }
                    lags.extend(a..=b);
                }
                None => lags.push(parse_one(part)?),
            }
        }
    }
    lags.sort_unstable();
    lags.dedup();
    if is_output && lags.first() == Some(&0) {
        return Err(bad(
            "output lag 0 would feed the target itself; output lags start at 1".into(),
        ));
    }
    Ok(lags)
}

/// A checked structure: the kind, its lags and the channel counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "StructureSpec", into = "StructureSpec")]
pub struct Structure {
    kind: StructureKind,
    input_lags: Vec<usize>,
    output_lags: Vec<usize>,
    n_inputs: usize,
    n_outputs: usize,
}

/// The stored form of a [`Structure`], re-checked on load.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StructureSpec {
    /// The structure kind.
    pub kind: StructureKind,
    /// Input lags in samples.
    pub input_lags: Vec<usize>,
    /// Output lags in samples.
    pub output_lags: Vec<usize>,
    /// Number of input channels.
    pub n_inputs: usize,
    /// Number of output channels.
    pub n_outputs: usize,
}

impl TryFrom<StructureSpec> for Structure {
    type Error = CoreError;
    fn try_from(s: StructureSpec) -> Result<Self> {
        Structure::new(s.kind, s.input_lags, s.output_lags, s.n_inputs, s.n_outputs)
    }
}

impl From<Structure> for StructureSpec {
    fn from(s: Structure) -> Self {
        StructureSpec {
            kind: s.kind,
            input_lags: s.input_lags,
            output_lags: s.output_lags,
            n_inputs: s.n_inputs,
            n_outputs: s.n_outputs,
        }
    }
}

impl Structure {
    /// Checks the lags against the kind: `ff` uses only `u(n)`, `ftdnn` has no output lags,
    /// the NARX kinds need at least one output lag.
    pub fn new(
        kind: StructureKind,
        mut input_lags: Vec<usize>,
        mut output_lags: Vec<usize>,
        n_inputs: usize,
        n_outputs: usize,
    ) -> Result<Self> {
        if n_inputs == 0 || n_outputs == 0 {
            return Err(CoreError::setting(
                "channels",
                "need at least one input and one output",
            ));
        }
        input_lags.sort_unstable();
        input_lags.dedup();
        output_lags.sort_unstable();
        output_lags.dedup();
        if input_lags.iter().chain(&output_lags).any(|&l| l > MAX_LAG) {
            return Err(CoreError::setting(
                "delays",
                format!("a lag exceeds {MAX_LAG} samples"),
            ));
        }
        if output_lags.first() == Some(&0) {
            return Err(CoreError::setting(
                "output-delays",
                "output lags start at 1",
            ));
        }
        match kind {
            StructureKind::Ff => {
                if input_lags != [0] && !input_lags.is_empty() {
                    return Err(CoreError::setting(
                        "input-delays",
                        "ff is static: it uses u(n) only (use ftdnn for delayed inputs)",
                    ));
                }
                input_lags = vec![0];
                if !output_lags.is_empty() {
                    return Err(CoreError::setting(
                        "output-delays",
                        "ff has no output feedback",
                    ));
                }
            }
            StructureKind::Ftdnn => {
                if !output_lags.is_empty() {
                    return Err(CoreError::setting(
                        "output-delays",
                        "ftdnn has no output feedback (use narx or narx-sp)",
                    ));
                }
                if input_lags.is_empty() {
                    return Err(CoreError::setting("input-delays", "ftdnn needs input lags"));
                }
            }
            StructureKind::Narx | StructureKind::NarxSp => {
                if output_lags.is_empty() {
                    return Err(CoreError::setting(
                        "output-delays",
                        format!("{kind} needs at least one output delay"),
                    ));
                }
            }
        }
        Ok(Structure {
            kind,
            input_lags,
            output_lags,
            n_inputs,
            n_outputs,
        })
    }

    /// The structure kind.
    pub fn kind(&self) -> StructureKind {
        self.kind
    }
    /// Input lags in samples, sorted and without repeats; `[0]` for `ff`.
    pub fn input_lags(&self) -> &[usize] {
        &self.input_lags
    }
    /// Output lags in samples, sorted and without repeats, each at least 1; empty for `ff` and
    /// `ftdnn`.
    pub fn output_lags(&self) -> &[usize] {
        &self.output_lags
    }
    /// Number of input channels.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }
    /// Number of output channels.
    pub fn n_outputs(&self) -> usize {
        self.n_outputs
    }

    /// Length of the regressor vector.
    pub fn n_regressors(&self) -> usize {
        self.input_lags.len() * self.n_inputs + self.output_lags.len() * self.n_outputs
    }

    /// The longest lag: the first sample that has a full regressor.
    pub fn max_lag(&self) -> usize {
        let u = self.input_lags.last().copied().unwrap_or(0);
        let y = self.output_lags.last().copied().unwrap_or(0);
        u.max(y)
    }

    /// Fills the regressor for sample `n` (`n >= max_lag`): inputs first (channel by channel,
    /// lags ascending), then outputs. `u[c]` and `y[c]` are whole channels; `y` is read only
    /// at `n - lag` with `lag >= 1`, so it may be a partly simulated record.
    /// Channels may be slices or vectors, so a record being simulated is read in place.
    #[inline]
    pub fn regressor<U: AsRef<[f64]>, Y: AsRef<[f64]>>(
        &self,
        u: &[U],
        y: &[Y],
        n: usize,
        out: &mut [f64],
    ) {
        let mut k = 0;
        for ch in u {
            let ch = ch.as_ref();
            for &lag in &self.input_lags {
                out[k] = ch[n - lag];
                k += 1;
            }
        }
        for ch in y {
            let ch = ch.as_ref();
            for &lag in &self.output_lags {
                out[k] = ch[n - lag];
                k += 1;
            }
        }
    }
}
