//! Signal specs from flags, as the command line gives them (`signal chirp --f1 100`): a
//! kind's defaults with parameters set by name, so that every parameter of every kind is
//! reachable and a flag the kind lacks is refused, naming the flags it has.

use super::{Segment, SignalSpec};
use crate::error::{CoreError, Result};
use serde::Serialize;
use serde_json::{json, Map, Value};

/// The value of one flag.
#[derive(Debug, Clone, PartialEq)]
pub enum FlagValue {
    /// A number (seconds, volts, hertz).
    Number(f64),
    /// A whole number (samples, an order, a count of periods); also taken as a number.
    Count(u64),
    /// Numbers (frequencies); a single number is also taken as a list of one.
    Numbers(Vec<f64>),
    /// A word: one of the choices of the flag (a phase, a hold spacing).
    Word(String),
    /// The segments of a random-segments signal, as [`parse_segments`] reads them.
    Segments(Vec<Segment>),
}

/// What a flag takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Takes {
    Number,
    Count,
    Numbers,
    Word,
    Segments,
}

/// Every flag, named as its parameter (`min_hold` for `--min-hold`), with what it takes.
const FLAGS: [(&str, Takes); 26] = [
    ("amplitude", Takes::Number),
    ("duration", Takes::Number),
    ("freqs", Takes::Numbers),
    ("samples_per_sine", Takes::Count),
    ("tail_freqs", Takes::Numbers),
    ("tail_amplitude", Takes::Number),
    ("tail_duration", Takes::Number),
    ("phase", Takes::Word),
    ("peak", Takes::Number),
    ("f0", Takes::Number),
    ("f1", Takes::Number),
    ("t1", Takes::Number),
    ("min", Takes::Number),
    ("max", Takes::Number),
    ("hold", Takes::Number),
    ("min_hold", Takes::Number),
    ("max_hold", Takes::Number),
    ("hold_spacing", Takes::Word),
    ("segments", Takes::Segments),
    ("step_time", Takes::Number),
    ("initial", Takes::Number),
    ("order", Takes::Count),
    ("clock_samples", Takes::Count),
    ("periods", Takes::Count),
    ("low", Takes::Number),
    ("high", Takes::Number),
];

/// The flag of parameter `name`, as the command line writes it: `--min-hold`.
fn flag(name: &str) -> String {
    format!("--{}", name.replace('_', "-"))
}

impl SignalSpec {
    /// The spec of `kind` (a name of [`KINDS`](super::KINDS)) with its default parameters
    /// and `flags` applied in order. A flag is named as its parameter (`min_hold` for
    /// `--min-hold`); `amplitude` also sets the level limits of the random kinds and the
    /// PRBS to `[-A, A]`, and `duration` the piece length of the sines. An unknown flag, a
    /// flag the kind lacks, or a value of the wrong type or not finite is refused naming the
    /// flag. The result is not yet checked against a sample rate ([`SignalSpec::validate`]).
    pub fn from_flags(kind: &str, flags: &[(&str, FlagValue)]) -> Result<SignalSpec> {
        let default = SignalSpec::default_for(kind)?;
        let mut value =
            serde_json::to_value(&default).map_err(|e| CoreError::setting(kind, e.to_string()))?;
        let fields = value
            .as_object_mut()
            .ok_or_else(|| CoreError::setting(kind, "a signal spec is not a JSON object"))?;
        for (name, v) in flags {
            let Some(&(name, takes)) = FLAGS.iter().find(|(n, _)| n == name) else {
                return Err(CoreError::setting(flag(name), "is not a signal parameter"));
            };
            apply(fields, kind, name, to_json(name, takes, v)?)?;
        }
        serde_json::from_value(value)
            .map_err(|e| CoreError::setting(kind, format!("invalid parameters: {e}")))
    }
}

/// The value of flag `name` as the spec's JSON holds it, checked against what it takes.
fn to_json(name: &str, takes: Takes, v: &FlagValue) -> Result<Value> {
    let finite = |x: f64| {
        if x.is_finite() {
            Ok(json!(x))
        } else {
            Err(CoreError::setting(
                flag(name),
                format!("must be finite, got {x}"),
            ))
        }
    };
    match (takes, v) {
        (Takes::Number, FlagValue::Number(x)) => finite(*x),
        (Takes::Number, FlagValue::Count(n)) => Ok(json!(*n as f64)),
        (Takes::Count, FlagValue::Count(n)) => Ok(json!(n)),
        (Takes::Numbers, FlagValue::Numbers(xs)) => xs
            .iter()
            .map(|&x| finite(x))
            .collect::<Result<Vec<_>>>()
            .map(Value::Array),
        (Takes::Numbers, FlagValue::Number(x)) => Ok(json!([finite(*x)?])),
        (Takes::Numbers, FlagValue::Count(n)) => Ok(json!([*n as f64])),
        (Takes::Word, FlagValue::Word(w)) => Ok(json!(w)),
        (Takes::Segments, FlagValue::Segments(segs)) => segs
            .iter()
            .map(|s| {
                Ok(json!({
                    "duration": finite(s.duration)?,
                    "min": finite(s.min)?,
                    "max": finite(s.max)?,
                }))
            })
            .collect::<Result<Vec<_>>>()
            .map(Value::Array),
        (takes, _) => Err(CoreError::setting(
            flag(name),
            match takes {
                Takes::Number => "takes a number",
                Takes::Count => "takes a whole number",
                Takes::Numbers => "takes numbers, comma-separated",
                Takes::Word => "takes a word",
                Takes::Segments => "takes segments DURATION:MIN:MAX, comma-separated",
            },
        )),
    }
}

/// Sets one parameter, mapping the generic flags onto the kind's own names: `amplitude` to
/// the level limits of the random kinds and prbs, `duration` to the sines' piece length.
fn apply(fields: &mut Map<String, Value>, kind: &str, name: &str, v: Value) -> Result<()> {
    let has = |f: &Map<String, Value>, k: &str| f.contains_key(k) || optional_field(kind, k);
    if has(fields, name) {
        fields.insert(name.into(), v);
        return Ok(());
    }
    match name {
        "amplitude" if fields.contains_key("min") => {
            let a = v.as_f64().unwrap_or(f64::NAN);
            fields.insert("min".into(), json!(-a));
            fields.insert("max".into(), json!(a));
        }
        "amplitude" if fields.contains_key("segments") => {
            let a = v.as_f64().unwrap_or(f64::NAN);
            if let Some(segs) = fields.get_mut("segments").and_then(Value::as_array_mut) {
                for s in segs.iter_mut().filter_map(Value::as_object_mut) {
                    s.insert("min".into(), json!(-a));
                    s.insert("max".into(), json!(a));
                }
            }
        }
        "amplitude" if fields.contains_key("low") => {
            let a = v.as_f64().unwrap_or(f64::NAN);
            fields.insert("low".into(), json!(-a));
            fields.insert("high".into(), json!(a));
        }
        "duration" if optional_field(kind, "seconds_per_sine") => {
            fields.remove("samples_per_sine");
            fields.insert("seconds_per_sine".into(), v);
        }
        _ => {
            let mut names: Vec<String> = kind_flags(fields, kind).map(|(k, _)| flag(k)).collect();
            names.sort();
            return Err(CoreError::setting(
                flag(name),
                format!(
                    "does not apply to the {kind} signal; its parameters are {}",
                    names.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// The flags kind `kind` takes, optional ones (absent from the default `fields`) included,
/// in the order of [`FLAGS`].
fn kind_flags<'a>(
    fields: &'a Map<String, Value>,
    kind: &'a str,
) -> impl Iterator<Item = (&'static str, Takes)> + 'a {
    FLAGS.iter().copied().filter(move |(k, _)| {
        fields.contains_key(*k)
            || optional_field(kind, k)
            || match *k {
                "amplitude" => ["min", "segments", "low"]
                    .iter()
                    .any(|f| fields.contains_key(*f)),
                "duration" => optional_field(kind, "seconds_per_sine"),
                _ => false,
            }
    })
}

/// The words a word flag takes.
pub const WORDS: [(&str, &[&str]); 2] = [
    ("phase", &["zero", "random", "schroeder"]),
    ("hold_spacing", &["uniform", "log"]),
];

/// One parameter of a signal kind, as a form or a help text shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Parameter {
    /// The name [`SignalSpec::from_flags`] takes (`min_hold`).
    pub name: &'static str,
    /// The command-line flag (`--min-hold`).
    pub flag: String,
    /// `number`, `count`, `numbers`, `word` or `segments`.
    pub takes: &'static str,
    /// The kind's default, as its spec's JSON holds it; `null` where the kind computes it.
    pub default: Value,
    /// The words a word parameter takes; empty for the others.
    pub choices: &'static [&'static str],
}

impl SignalSpec {
    /// The parameters kind `kind` takes with their defaults: the description the command
    /// line and the workbench's form are both made from, so the two cannot drift.
    pub fn parameters(kind: &str) -> Result<Vec<Parameter>> {
        let value = serde_json::to_value(SignalSpec::default_for(kind)?)
            .map_err(|e| CoreError::setting(kind, e.to_string()))?;
        let fields = value.as_object().cloned().unwrap_or_default();
        let generic = |name: &str| match name {
            "amplitude" => fields
                .get("max")
                .or_else(|| fields.get("high"))
                .or_else(|| fields.get("segments").and_then(|s| s.get(0)?.get("max")))
                .cloned(),
            _ => None,
        };
        Ok(kind_flags(&fields, kind)
            .map(|(name, takes)| Parameter {
                name,
                flag: flag(name),
                takes: match takes {
                    Takes::Number => "number",
                    Takes::Count => "count",
                    Takes::Numbers => "numbers",
                    Takes::Word => "word",
                    Takes::Segments => "segments",
                },
                default: fields
                    .get(name)
                    .cloned()
                    .or_else(|| generic(name))
                    .unwrap_or(Value::Null),
                choices: WORDS
                    .iter()
                    .find(|(w, _)| *w == name)
                    .map_or(&[], |(_, c)| c),
            })
            .collect())
    }
}

/// Optional parameters that a default spec leaves out of its JSON.
fn optional_field(kind: &str, name: &str) -> bool {
    matches!(
        (kind, name),
        (
            "sines" | "sines-multi",
            "samples_per_sine" | "seconds_per_sine"
        ) | ("multisine", "peak")
            | ("chirp", "f1" | "t1")
            | ("prbs", "periods" | "duration")
    )
}

/// Segments written `DURATION:MIN:MAX` (s, V, V), comma-separated, as
/// `2:-0.5:0.5,2:-0.33:0.33`; the count and the values are checked by
/// [`SignalSpec::validate`].
pub fn parse_segments(text: &str) -> Result<Vec<Segment>> {
    text.split(',')
        .map(|s| {
            let nums: Option<Vec<f64>> = s
                .split(':')
                .map(|p| p.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
                .collect();
            match nums.as_deref() {
                Some(&[duration, min, max]) => Ok(Segment { duration, min, max }),
                _ => Err(CoreError::setting(
                    "--segments",
                    format!("`{s}` is not DURATION:MIN:MAX (three finite numbers)"),
                )),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::{Chirp, RandomSegments};

    #[test]
    fn flags_set_parameters_by_name() {
        let spec = SignalSpec::from_flags(
            "chirp",
            &[
                ("f1", FlagValue::Number(100.0)),
                ("amplitude", FlagValue::Count(2)),
            ],
        )
        .unwrap();
        let want = Chirp {
            f1: Some(100.0),
            amplitude: 2.0,
            ..Chirp::default()
        };
        assert_eq!(spec, SignalSpec::Chirp(want));
    }

    #[test]
    fn amplitude_sets_the_segment_limits() {
        let segs = parse_segments("1:-2:2, 0.5 : 0 : 1").unwrap();
        let spec = SignalSpec::from_flags(
            "random-segments",
            &[
                ("segments", FlagValue::Segments(segs)),
                ("amplitude", FlagValue::Number(0.25)),
            ],
        )
        .unwrap();
        let SignalSpec::RandomSegments(RandomSegments { segments, .. }) = spec else {
            panic!("{spec:?}")
        };
        let limits: Vec<_> = segments
            .iter()
            .map(|s| (s.duration, s.min, s.max))
            .collect();
        assert_eq!(limits, [(1.0, -0.25, 0.25), (0.5, -0.25, 0.25)]);
    }

    #[test]
    fn every_parameter_of_every_kind_is_taken_with_its_default_and_every_choice() {
        for kind in crate::signal::KINDS {
            let params = SignalSpec::parameters(kind).unwrap();
            assert!(
                params
                    .iter()
                    .any(|p| matches!(p.name, "duration" | "periods" | "segments")),
                "{kind}: {params:?}"
            );
            for p in params {
                let values: Vec<FlagValue> = match p.takes {
                    "word" => p
                        .choices
                        .iter()
                        .map(|w| FlagValue::Word(w.to_string()))
                        .collect(),
                    "number" => vec![FlagValue::Number(p.default.as_f64().unwrap_or(1.0))],
                    "count" => vec![FlagValue::Count(p.default.as_u64().unwrap_or(8))],
                    "numbers" => vec![FlagValue::Numbers(vec![5.0, 10.0])],
                    _ => vec![FlagValue::Segments(parse_segments("1:-1:1").unwrap())],
                };
                assert!(!values.is_empty(), "{kind} {}", p.name);
                for v in values {
                    SignalSpec::from_flags(kind, &[(p.name, v.clone())])
                        .unwrap_or_else(|e| panic!("{kind} {} {v:?}: {e}", p.name));
                }
            }
        }
        let chirp = SignalSpec::parameters("chirp").unwrap();
        let f1 = chirp.iter().find(|p| p.name == "f1").unwrap();
        assert_eq!((f1.flag.as_str(), &f1.default), ("--f1", &Value::Null));
        let random = SignalSpec::parameters("random-steps").unwrap();
        let a = random.iter().find(|p| p.name == "amplitude").unwrap();
        assert_eq!(a.default, json!(0.5));
    }

    #[test]
    fn bad_flags_are_refused_naming_the_flag() {
        let err = |kind, name, v| {
            SignalSpec::from_flags(kind, &[(name, v)])
                .unwrap_err()
                .to_string()
        };
        let e = err("step", "order", FlagValue::Count(5));
        assert!(e.contains("--order") && e.contains("--step-time"), "{e}");
        let e = err("step", "kind", FlagValue::Word("chirp".into()));
        assert!(
            e.contains("--kind") && e.contains("not a signal parameter"),
            "{e}"
        );
        let e = err("step", "amplitude", FlagValue::Number(f64::INFINITY));
        assert!(e.contains("--amplitude") && e.contains("finite"), "{e}");
        let e = err("step", "amplitude", FlagValue::Word("lots".into()));
        assert!(e.contains("--amplitude") && e.contains("a number"), "{e}");
        let e = err("multisine", "phase", FlagValue::Word("odd".into()));
        assert!(e.contains("odd") && e.contains("schroeder"), "{e}");
        for bad in ["1:2", "1:2:3:4", "1:2:x", "nan:0:1", ""] {
            let e = parse_segments(bad).unwrap_err().to_string();
            assert!(
                e.contains("--segments") && e.contains(&format!("`{bad}`")),
                "{e}"
            );
        }
    }
}
