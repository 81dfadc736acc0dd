//! Plant files: the twin's parameters as TOML, every number either bare SI or a string
//! `"value unit"` (see [`crate::units`]). Keys left out keep their default; unknown keys,
//! unknown units and units of the wrong kind are refused naming the key, and the result is
//! checked by [`TwinParams::validate`], whose error names the field.

use crate::error::IoError;
use crate::units::convert;
use std::path::Path;
use sysid_core::gimbal::TwinParams;
use toml::{Table, Value};

/// What a key holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A number in the SI unit given (empty: dimensionless), shown also in the second unit.
    Num(&'static str, &'static str),
    /// A boolean switch (`true`/`false`).
    Bool,
    /// A non-negative integer.
    Count,
}

/// One key of a plant file: its dotted path, kind and meaning.
#[derive(Debug, Clone, Copy)]
pub struct Key {
    /// Dotted TOML path, `section.key` (or a bare top-level key).
    pub path: &'static str,
    /// What the value is.
    pub kind: Kind,
    /// A short description, written as the key's comment in [`plant_toml`].
    pub doc: &'static str,
}

const fn num(path: &'static str, si: &'static str, shown: &'static str, doc: &'static str) -> Key {
    Key {
        path,
        kind: Kind::Num(si, shown),
        doc,
    }
}

const fn flag(path: &'static str, doc: &'static str) -> Key {
    Key {
        path,
        kind: Kind::Bool,
        doc,
    }
}

const fn count(path: &'static str, doc: &'static str) -> Key {
    Key {
        path,
        kind: Kind::Count,
        doc,
    }
}

/// Every key, in file order; the second unit is the thesis's where it used one.
pub const KEYS: &[Key] = &[
    num(
        "sample_rate",
        "Hz",
        "Hz",
        "rate the input must be sampled at",
    ),
    count(
        "substeps",
        "RK4 sub-steps per sample, everywhere; 0 steps exponentially, RK4 only at the clip and stops",
    ),
    num(
        "gimbal.amp_gain",
        "",
        "",
        "amplifier open-loop gain G (V/V); the thesis gives none",
    ),
    num("gimbal.current_scale", "V/A", "V/A", "current feedback Kc"),
    num("gimbal.inductance", "H", "mH", "coil inductance L"),
    num("gimbal.resistance", "ohm", "ohm", "coil resistance R"),
    num(
        "gimbal.back_emf",
        "V*s/rad",
        "V*s/rad",
        "back-EMF constant Ke",
    ),
    num(
        "gimbal.torque_constant",
        "N*m/A",
        "in*lb/A",
        "torque constant K",
    ),
    num(
        "gimbal.inertia",
        "kg*m^2",
        "in*lb*s^2",
        "inertia J (from the 0.56 s period)",
    ),
    num(
        "gimbal.spring",
        "N*m/rad",
        "in*lb/rad",
        "flex-pivot spring Ks (includes the cables)",
    ),
    num(
        "gimbal.bias_torque",
        "N*m",
        "in*lb",
        "bias torque at zero angle (static imbalance)",
    ),
    num(
        "gimbal.damping",
        "N*m*s/rad",
        "in*lb*s/rad",
        "viscous damping: measured total less back-EMF",
    ),
    num("gimbal.gyro_wn", "rad/s", "Hz", "gyro natural frequency wn"),
    num("gimbal.gyro_q", "", "", "gyro quality factor Q"),
    flag("supply.enabled", "clip the amplifier output to the supply"),
    num(
        "supply.voltage",
        "V",
        "V",
        "supply voltage (28 V aircraft bus)",
    ),
    flag("friction.enabled", "Dahl bearing friction"),
    num(
        "friction.coulomb_torque",
        "N*m",
        "in*lb",
        "Coulomb level Tc",
    ),
    num(
        "friction.stiffness",
        "N*m/rad",
        "in*lb/rad",
        "rest stiffness s (presliding range Tc/s)",
    ),
    num("friction.exponent", "", "", "Dahl shape exponent i"),
    flag("cable.enabled", "cable hysteresis (Bouc-Wen)"),
    num(
        "cable.hysteresis_torque",
        "N*m",
        "in*lb",
        "hysteresis torque limit H",
    ),
    num(
        "cable.stiffness",
        "N*m/rad",
        "in*lb/rad",
        "elastic stiffness k of the hysteresis",
    ),
    flag("stops.enabled", "hard travel stops"),
    num(
        "stops.angle",
        "rad",
        "deg",
        "stop angle (either side of zero)",
    ),
    num(
        "stops.stiffness",
        "N*m/rad",
        "in*lb/rad",
        "contact stiffness",
    ),
    num(
        "stops.damping",
        "N*m*s/rad",
        "in*lb*s/rad",
        "contact damping",
    ),
    flag("mode.enabled", "structural mode of the gyro mount"),
    num("mode.frequency", "rad/s", "Hz", "modal natural frequency"),
    num("mode.damping_ratio", "", "", "modal damping ratio"),
    num(
        "sensor.noise_std",
        "rad/s",
        "rad/s",
        "white gyro noise std; 0 is off",
    ),
    num(
        "sensor.bias_drift",
        "rad/s^1.5",
        "rad/s^1.5",
        "bias random walk; 0 is off",
    ),
    count(
        "sensor.delay_samples",
        "transport delay of the measurement, 0 or 1 samples",
    ),
    flag(
        "adc.enabled",
        "ADC quantisation and clipping of the measured rate",
    ),
    num("adc.lsb", "rad/s", "rad/s", "quantisation step"),
    num("adc.full_scale", "rad/s", "rad/s", "range limit"),
];

fn plant_error(file: &Path, key: Option<&str>, reason: impl Into<String>) -> IoError {
    IoError::PlantFile {
        file: file.to_path_buf(),
        key: key.map(str::to_string),
        reason: reason.into(),
    }
}

/// Reads a plant file.
pub fn read_plant_file(path: &Path) -> Result<TwinParams, IoError> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::open(path, e))?;
    parse_plant(&text, path)
}

/// Parses plant-file text; `file` names it in errors.
pub fn parse_plant(text: &str, file: &Path) -> Result<TwinParams, IoError> {
    let user: Table = toml::from_str(text).map_err(|e| plant_error(file, None, e.to_string()))?;
    let mut tree = defaults_tree(file)?;
    let mut leaves = Vec::new();
    flatten(&user, "", &mut leaves);
    for (path, value) in leaves {
        let key = KEYS.iter().find(|k| k.path == path).ok_or_else(|| {
            let section = path.rsplit_once('.').map_or("", |(s, _)| s);
            let known: Vec<&str> = KEYS
                .iter()
                .filter(|k| k.path.rsplit_once('.').map_or("", |(s, _)| s) == section)
                .map(|k| k.path)
                .collect();
            let hint = if known.is_empty() {
                "no such section".to_string()
            } else {
                format!("known here: {}", known.join(", "))
            };
            plant_error(file, Some(&path), format!("unknown key; {hint}"))
        })?;
        let si = to_si(key.kind, value).map_err(|r| plant_error(file, Some(&path), r))?;
        set(&mut tree, &path, si);
    }
    let params: TwinParams = Value::Table(tree)
        .try_into()
        .map_err(|e: toml::de::Error| plant_error(file, None, e.to_string()))?;
    params.validate().map_err(|e| IoError::data(file, e))?;
    Ok(params)
}

/// A parameter that changes during a run: `KEY=VALUE@SECONDS`, the key a plant-file key,
/// the value as a plant file writes it (SI, or `"value unit"` without the quotes) or
/// relative to the value before the change (`+30%`, `-10%`).
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    /// The plant-file key, e.g. `gimbal.inertia`.
    pub key: &'static str,
    /// The new value.
    pub value: ChangeValue,
    /// When (s from the start).
    pub at: f64,
}

/// The value of a [`Change`].
#[derive(Debug, Clone, PartialEq)]
pub enum ChangeValue {
    /// As a plant file writes it: a number in SI, a boolean, a count, or "value unit".
    Set(Value),
    /// The value before the change times `1 + percent / 100`.
    Percent(f64),
}

impl std::fmt::Display for ChangeValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ChangeValue::Set(v) => write!(f, "{v}"),
            ChangeValue::Percent(p) => write!(f, "{p:+} % of the value before"),
        }
    }
}

impl Change {
    /// Reads `KEY=VALUE@SECONDS`; the error says which part is wrong.
    pub fn parse(text: &str) -> Result<Change, IoError> {
        let bad = |reason: String| {
            plant_error(Path::new("--change"), None, format!("`{text}`: {reason}"))
        };
        let (assignment, at) = text
            .rsplit_once('@')
            .ok_or_else(|| bad("write KEY=VALUE@SECONDS, e.g. gimbal.inertia=+30%@10".into()))?;
        let at: f64 = at
            .trim()
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| bad(format!("`{at}` is not a time in seconds (0 or more)")))?;
        let (key, value) = assignment
            .split_once('=')
            .ok_or_else(|| bad("write KEY=VALUE@SECONDS".into()))?;
        let key = KEYS.iter().find(|k| k.path == key.trim()).ok_or_else(|| {
            bad(format!(
                "`{}` is not a plant-file key (see plant show --toml)",
                key.trim()
            ))
        })?;
        let value = value.trim();
        let value = match value.strip_suffix('%') {
            Some(pct) => {
                let pct: f64 = pct
                    .trim()
                    .parse()
                    .ok()
                    .filter(|p: &f64| p.is_finite() && *p > -100.0)
                    .ok_or_else(|| bad(format!("`{value}` is not a percentage above -100 %")))?;
                if !matches!(key.kind, Kind::Num(..)) {
                    return Err(bad(format!(
                        "`{}` is not a number, so it takes no percentage",
                        key.path
                    )));
                }
                ChangeValue::Percent(pct)
            }
            None => ChangeValue::Set(
                value
                    .parse::<Value>()
                    .unwrap_or_else(|_| Value::String(value.to_string())),
            ),
        };
        Ok(Change {
            key: key.path,
            value,
            at,
        })
    }

    /// `params` with this change applied, checked as a plant file is.
    pub fn apply(&self, params: &TwinParams) -> Result<TwinParams, IoError> {
        let file = Path::new("--change");
        let key = KEYS
            .iter()
            .find(|k| k.path == self.key)
            .expect("a parsed change names a key");
        let mut tree = match Value::try_from(params.clone()) {
            Ok(Value::Table(t)) => t,
            _ => {
                return Err(plant_error(
                    file,
                    None,
                    "the parameters do not form a table",
                ))
            }
        };
        let si = match &self.value {
            ChangeValue::Set(v) => to_si(key.kind, v.clone()),
            ChangeValue::Percent(pct) => match get(&tree, self.key) {
                Some(Value::Float(x)) => Ok(Value::Float(x * (1.0 + pct / 100.0))),
                _ => Err("not a number".to_string()),
            },
        }
        .map_err(|r| plant_error(file, Some(self.key), r))?;
        set(&mut tree, self.key, si);
        let changed: TwinParams = Value::Table(tree)
            .try_into()
            .map_err(|e: toml::de::Error| plant_error(file, Some(self.key), e.to_string()))?;
        changed.validate().map_err(|e| IoError::data(file, e))?;
        Ok(changed)
    }
}

fn get<'a>(tree: &'a Table, path: &str) -> Option<&'a Value> {
    match path.split_once('.') {
        Some((section, key)) => tree.get(section)?.as_table()?.get(key),
        None => tree.get(path),
    }
}

/// The defaults as a TOML tree in SI.
fn defaults_tree(file: &Path) -> Result<Table, IoError> {
    match Value::try_from(TwinParams::default()) {
        Ok(Value::Table(t)) => Ok(t),
        _ => Err(plant_error(file, None, "the defaults do not form a table")),
    }
}

/// The leaves of `table` with their dotted paths; a section written as a plain value, or
/// a table where a value belongs, arrives as a leaf whose path the key list then refuses.
fn flatten(table: &Table, prefix: &str, out: &mut Vec<(String, Value)>) {
    for (k, v) in table {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            Value::Table(t) if !KEYS.iter().any(|key| key.path == path) => flatten(t, &path, out),
            _ => out.push((path, v.clone())),
        }
    }
}

/// The value of a key in SI, as the defaults tree holds it.
fn to_si(kind: Kind, value: Value) -> Result<Value, String> {
    match (kind, value) {
        (Kind::Num(_, _), Value::Integer(i)) => Ok(Value::Float(i as f64)),
        (Kind::Num(_, _), Value::Float(x)) => Ok(Value::Float(x)),
        (Kind::Num(si, _), Value::String(s)) => convert(&s, si).map(Value::Float),
        (Kind::Num(si, _), v) => Err(format!(
            "expected a number in {} or a string \"value unit\", got {}",
            if si.is_empty() { "plain numbers" } else { si },
            v.type_str()
        )),
        (Kind::Bool, Value::Boolean(b)) => Ok(Value::Boolean(b)),
        (Kind::Bool, v) => Err(format!("expected true or false, got {}", v.type_str())),
        (Kind::Count, Value::Integer(i)) if i >= 0 => Ok(Value::Integer(i)),
        (Kind::Count, v) => Err(format!("expected a non-negative integer, got {v}")),
    }
}

fn set(tree: &mut Table, path: &str, v: Value) {
    match path.split_once('.') {
        Some((section, key)) => {
            if let Some(Value::Table(t)) = tree.get_mut(section) {
                t.insert(key.to_string(), v);
            }
        }
        None => {
            tree.insert(path.to_string(), v);
        }
    }
}

/// One key's value: SI (with its unit) and, for numbers, in the key's second unit.
#[derive(Debug, Clone)]
pub struct Shown {
    /// The key shown.
    pub key: Key,
    /// The value as TOML would write it in SI: a number, `true`/`false` or a count.
    pub si: String,
    /// The value in the second unit, when that unit differs from SI.
    pub other: Option<(f64, &'static str)>,
}

/// Every key of `params` with its value, for printing.
pub fn shown(params: &TwinParams) -> Vec<Shown> {
    let tree = match Value::try_from(params.clone()) {
        Ok(Value::Table(t)) => t,
        _ => Table::new(),
    };
    KEYS.iter()
        .map(|&key| {
            let v = match key.path.split_once('.') {
                Some((s, k)) => tree.get(s).and_then(|t| t.get(k)),
                None => tree.get(key.path),
            };
            let (si, other) = match (key.kind, v) {
                (Kind::Num(si, shown), Some(Value::Float(x))) => {
                    let other = (shown != si).then(|| {
                        let k = convert(&format!("1 {si}"), shown).unwrap_or(f64::NAN);
                        (x * k, shown)
                    });
                    (format!("{x}"), other)
                }
                (_, Some(v)) => (v.to_string(), None),
                (_, None) => (String::new(), None),
            };
            Shown { key, si, other }
        })
        .collect()
}

/// `params` as a commented plant file that [`parse_plant`] reads back exactly: values in SI
/// (shortest round-trip decimals), the second unit in the comment.
pub fn plant_toml(params: &TwinParams) -> String {
    let mut out = String::from(
        "# gimbal-sysid plant file: the digital twin's parameters.\n\
         # A number is SI, or a string \"value unit\" such as \"203 in-lb/rad\", \"4.23 mH\",\n\
         # \"100 Hz\" (converted to rad/s where a rate is wanted) or \"5 deg\". Keys left out\n\
         # keep their defaults; unknown keys and units are refused.\n",
    );
    let mut section = "";
    for s in shown(params) {
        let (sec, name) = s.key.path.split_once('.').unwrap_or(("", s.key.path));
        if sec != section {
            out.push_str(&format!("\n[{sec}]\n"));
            section = sec;
        }
        let value = match s.key.kind {
            Kind::Num(unit, _) if !unit.is_empty() => format!("\"{} {unit}\"", s.si),
            _ => s.si.clone(),
        };
        let other = s
            .other
            .map_or(String::new(), |(v, u)| format!(" (= {} {u})", sig(v)));
        out.push_str(&format!("{name} = {value}  # {}{other}\n", s.key.doc));
    }
    out
}

/// `v` to 6 significant digits, for comments.
fn sig(v: f64) -> String {
    let s = format!("{v:.5e}");
    s.parse::<f64>().map_or(s, |x| format!("{x}"))
}
