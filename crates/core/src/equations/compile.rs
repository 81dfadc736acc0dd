//! From text to expressions: names checked, every expression parsed once and differentiated
//! symbolically with respect to every name it reads.
//!
//! Every name has a slot in one vector of variables,
//! `[states, inputs, T, parameters, measured outputs]` (`T` only with a network term; the
//! measured outputs only in start values); an expression reads its own variables from their
//! slots.

use super::Equations;
use crate::error::{CoreError, Result};
use exmex::prelude::*;
use exmex::{Differentiate, FloatOpsFactory, MakeOperators};

/// Names read by one expression, at most (a fixed buffer gathers them).
const MAX_NAMES: usize = 32;

/// One parsed expression and the slots of the names it reads, in exmex's (sorted) order.
#[derive(Debug, Clone)]
pub(crate) struct Expr {
    flat: FlatEx<f64>,
    slots: Vec<usize>,
}

impl Expr {
    /// The value at the variables `vars` (NaN where exmex fails, which training refuses).
    #[inline]
    pub(crate) fn eval(&self, vars: &[f64]) -> f64 {
        let mut buf = [0.0; MAX_NAMES];
        for (b, &s) in buf.iter_mut().zip(&self.slots) {
            *b = vars[s];
        }
        self.flat.eval(&buf[..self.slots.len()]).unwrap_or(f64::NAN)
    }

    /// Whether the expression reads the variable at `slot`.
    fn reads(&self, slot: usize) -> bool {
        self.slots.contains(&slot)
    }

    /// The derivative with respect to its `k`-th name, reading only the names it still
    /// contains (exmex keeps all its parent's names: re-parsing its text drops the others).
    fn partial(&self, k: usize) -> std::result::Result<Expr, String> {
        let d = self
            .flat
            .clone()
            .partial(k)
            .map_err(|e| e.msg().to_string())?;
        let flat = FlatEx::<f64>::parse(d.unparse()).map_err(|e| e.msg().to_string())?;
        let names = self.flat.var_names();
        let slots = flat
            .var_names()
            .iter()
            .map(|n| self.slots[names.iter().position(|m| m == n).expect("a parent's name")])
            .collect();
        Ok(Expr { flat, slots })
    }
}

/// An expression with its partial derivatives with respect to every slot it reads.
#[derive(Debug, Clone)]
pub(crate) struct Term {
    pub(crate) value: Expr,
    /// `(slot, d value / d variable)`, in slot order.
    pub(crate) partials: Vec<(usize, Expr)>,
}

/// The equations parsed, with the layout of the variable vector.
#[derive(Debug, Clone)]
pub(crate) struct Compiled {
    pub(crate) n_states: usize,
    pub(crate) n_inputs: usize,
    /// Whether slot `n_states + n_inputs` is the network term.
    pub(crate) has_term: bool,
    /// Number of parameters.
    pub(crate) n_params: usize,
    /// `dx/dt`, one per state.
    pub(crate) derivatives: Vec<Term>,
    /// `y`, one per output (states and parameters only).
    pub(crate) outputs: Vec<Term>,
    /// `x(0)`, one per state (parameters, and the record's inputs and measured outputs at
    /// its first sample).
    pub(crate) starts: Vec<Term>,
    /// Where the derivatives are affine in the states, inputs and `T`: per state, per slot of
    /// those it reads, the coefficient (which reads parameters only) with its derivatives.
    pub(crate) affine: Option<Vec<Vec<(usize, Term)>>>,
    /// Slots of the network's features (states or inputs).
    pub(crate) features: Vec<usize>,
}

impl Compiled {
    /// Slot of the first parameter; the slots before it are the states, inputs and `T`,
    /// what a sample's step moves (the Jacobians' first columns).
    pub(crate) fn first_param(&self) -> usize {
        self.n_states + self.n_inputs + usize::from(self.has_term)
    }

    /// Slot of the first measured output (start values only).
    pub(crate) fn first_output(&self) -> usize {
        self.first_param() + self.n_params
    }
}

/// What a name may be used for in an expression.
#[derive(Clone, Copy, PartialEq)]
enum Scope {
    /// States, inputs, `T` and parameters.
    Derivative,
    /// States and parameters.
    Output,
    /// Parameters, and the record's inputs and measured outputs at its first sample.
    Start,
}

/// Where exmex would read `text` otherwise than its writer most likely meant, the advice:
/// a number with an exponent (exmex has none: `1e-3` is `1`, `e`, `-3`), and a unary minus
/// before a power (exmex binds it tighter: `-x^2` is `(-x)^2`).
fn pitfall(text: &str) -> Option<&'static str> {
    let chars: Vec<char> = text.chars().filter(|c| !c.is_whitespace()).collect();
    let word = |c: char| c.is_alphanumeric() || c == '_' || c == '.';
    for (i, &c) in chars.iter().enumerate() {
        let before = i.checked_sub(1).map(|k| chars[k]);
        // A number starts at a digit not inside a word; `2e3`, `1.5E-3` have an exponent.
        if c.is_ascii_digit() && !before.is_some_and(word) {
            let mut k = i;
            while k < chars.len() && (chars[k].is_ascii_digit() || chars[k] == '.') {
                k += 1;
            }
            if k + 1 < chars.len()
                && (chars[k] == 'e' || chars[k] == 'E')
                && (chars[k + 1].is_ascii_digit() || chars[k + 1] == '-' || chars[k + 1] == '+')
            {
                return Some(
                    "numbers in equations take no exponent (exmex reads `1e-3` as 1, e, -3): write 0.001, or make the number a parameter",
                );
            }
        }
        // A unary minus: at the start, or after an operator or an opening bracket.
        let unary = c == '-' && before.is_none_or(|b| "+-*/^(,".contains(b));
        if unary {
            // Its operand: a name or number, or a bracketed group, then `^`?
            let mut k = i + 1;
            if chars.get(k) == Some(&'(') {
                let mut depth = 0;
                while k < chars.len() {
                    match chars[k] {
                        '(' => depth += 1,
                        ')' => depth -= 1,
                        _ => {}
                    }
                    k += 1;
                    if depth == 0 {
                        break;
                    }
                }
            } else {
                while k < chars.len() && word(chars[k]) {
                    k += 1;
                }
            }
            if chars.get(k) == Some(&'^') {
                return Some(
                    "exmex binds a unary minus tighter than `^` (`-x^2` is (-x)^2): write -(x^2), or (-x)^2 if that is meant",
                );
            }
        }
    }
    None
}

/// What a declared name is, for messages.
fn kind_name(kind: &str) -> &'static str {
    match kind {
        "state" => "state",
        "input" => "input",
        "network" => "network term",
        "parameter" => "parameter",
        _ => "output",
    }
}

fn bad(field: String, reason: impl Into<String>) -> CoreError {
    CoreError::setting(field, reason)
}

/// Parses and checks every name and expression; errors name the field (`state.omega.derivative`).
pub(crate) fn compile(eq: &Equations) -> Result<Compiled> {
    let reserved: Vec<String> = FloatOpsFactory::<f64>::make()
        .iter()
        .map(|op| op.repr().to_string())
        .collect();
    if !(1..=1000).contains(&eq.substeps) {
        return Err(bad(
            "substeps".into(),
            format!(
                "{} Runge-Kutta steps per sample; give 1 to 1000",
                eq.substeps
            ),
        ));
    }
    if eq.states.is_empty() || eq.inputs.is_empty() || eq.outputs.is_empty() {
        return Err(bad(
            "state".into(),
            "a model needs at least one input, one state and one output",
        ));
    }
    let mut names: Vec<(String, &str)> = Vec::new();
    let mut declare = |kind: &str, name: &str| -> Result<()> {
        let field = format!("{kind}.{name}");
        let ident = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ident {
            return Err(bad(
                field,
                format!(
                    "`{name}` is not a name: use letters, digits and _, starting with a letter"
                ),
            ));
        }
        if reserved.iter().any(|r| r == name) {
            return Err(bad(
                field,
                format!("`{name}` is a function or constant of the equations' language"),
            ));
        }
        if let Some((_, first)) = names.iter().find(|(n, _)| n == name) {
            return Err(bad(
                field,
                format!("`{name}` is already declared as a {first}"),
            ));
        }
        names.push((name.to_string(), kind_name(kind)));
        Ok(())
    };
    for s in &eq.states {
        declare("state", &s.name)?;
    }
    for i in &eq.inputs {
        declare("input", &i.name)?;
    }
    if let Some(t) = &eq.network {
        declare("network", &t.name)?;
    }
    for p in &eq.parameters {
        declare("parameter", &p.name)?;
        let field = format!("parameter.{}", p.name);
        if !p.value.is_finite()
            || p.min.is_some_and(|m| !m.is_finite() || m > p.value)
            || p.max.is_some_and(|m| !m.is_finite() || m < p.value)
        {
            return Err(bad(
                field,
                format!(
                    "value {} must be finite and within its bounds [{}, {}]",
                    p.value,
                    p.min.map_or("-inf".into(), |m| m.to_string()),
                    p.max.map_or("inf".into(), |m| m.to_string())
                ),
            ));
        }
        if p.free && p.is_log() && p.value <= 0.0 {
            return Err(bad(
                field,
                "a free parameter bounded below by zero is fitted as a logarithm: it must start positive",
            ));
        }
    }
    for o in &eq.outputs {
        declare("output", &o.name)?;
    }
    let (nx, nu) = (eq.states.len(), eq.inputs.len());
    let has_term = eq.network.is_some();
    let first_output = nx + nu + usize::from(has_term) + eq.parameters.len();
    let first_param = nx + nu + usize::from(has_term);
    let slot_of = |name: &str| names.iter().position(|(n, _)| n == name);
    let parse = |field: String, text: &str, scope: Scope| -> Result<Term> {
        if let Some(why) = pitfall(text) {
            return Err(bad(field, format!("`{text}`: {why}")));
        }
        let flat = FlatEx::<f64>::parse(text).map_err(|e| {
            // exmex appends its operator tables to some messages; the first clause says it.
            let msg = e.to_string();
            let msg = msg.split(", Operator {").next().unwrap_or(&msg).to_string();
            bad(field.clone(), format!("`{text}` does not parse: {msg}"))
        })?;
        if flat.var_names().len() > MAX_NAMES {
            return Err(bad(field, format!("reads more than {MAX_NAMES} names")));
        }
        let mut slots = Vec::new();
        for name in flat.var_names() {
            let Some(slot) = slot_of(name) else {
                return Err(bad(field, format!("`{name}` is not declared")));
            };
            let parameter = (first_param..first_output).contains(&slot);
            let allowed = match scope {
                Scope::Derivative => slot < first_output,
                Scope::Output => slot < nx || parameter,
                Scope::Start => parameter || slot >= first_output || (nx..nx + nu).contains(&slot),
            };
            if !allowed {
                let what = match scope {
                    Scope::Derivative => "a derivative reads states, inputs, parameters and the network term; the measured outputs only start the states",
                    Scope::Output => "an output reads states and parameters only",
                    Scope::Start => "a start value reads parameters, and the inputs and measured outputs at the record's first sample",
                };
                return Err(bad(field, format!("`{name}`: {what}")));
            }
            slots.push(slot);
        }
        let value = Expr { flat, slots };
        let mut partials = Vec::new();
        for (k, &slot) in value.slots.iter().enumerate() {
            let d = value.partial(k).map_err(|e| {
                bad(
                    field.clone(),
                    format!(
                        "`{text}` cannot be differentiated ({e}): use smooth functions (tanh for a sign, ln(1 + exp(k x))/k for a max)"
                    ),
                )
            })?;
            partials.push((slot, d));
        }
        partials.sort_by_key(|(s, _)| *s);
        Ok(Term { value, partials })
    };
    let derivatives = eq
        .states
        .iter()
        .map(|s| {
            parse(
                format!("state.{}.derivative", s.name),
                &s.derivative,
                Scope::Derivative,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let starts = eq
        .states
        .iter()
        .map(|s| parse(format!("state.{}.start", s.name), &s.start, Scope::Start))
        .collect::<Result<Vec<_>>>()?;
    let outputs = eq
        .outputs
        .iter()
        .map(|o| {
            parse(
                format!("output.{}.equation", o.name),
                &o.equation,
                Scope::Output,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let features = match &eq.network {
        Some(t) => {
            if t.features.is_empty() {
                return Err(bad(
                    "network.features".into(),
                    "name the states or inputs the network sees",
                ));
            }
            if !(t.scale.is_finite() && t.scale > 0.0) {
                return Err(bad("network.scale".into(), "must be a positive number"));
            }
            if !derivatives.iter().any(|d| d.value.reads(nx + nu)) {
                return Err(bad(
                    "network.name".into(),
                    format!("no derivative reads the network term `{}`", t.name),
                ));
            }
            t.features
                .iter()
                .map(|f| match slot_of(f) {
                    Some(s) if s < nx + nu => Ok(s),
                    _ => Err(bad(
                        "network.features".into(),
                        format!("`{f}` is not a state or an input"),
                    )),
                })
                .collect::<Result<Vec<_>>>()?
        }
        None => Vec::new(),
    };
    // Affine: no coefficient of a state, input or T reads a state, input or T.
    let dynamic = |s: usize| s < first_param;
    let affine = derivatives.iter().all(|d| {
        d.partials
            .iter()
            .filter(|(s, _)| dynamic(*s))
            .all(|(_, c)| c.slots.iter().all(|&v| !dynamic(v)))
    });
    let affine = if affine {
        let mut rows = Vec::new();
        for (d, s) in derivatives.iter().zip(&eq.states) {
            let mut row = Vec::new();
            for (slot, coef) in d.partials.iter().filter(|(s, _)| dynamic(*s)) {
                if coef.slots.is_empty() && coef.eval(&[]) == 0.0 {
                    continue;
                }
                let field = format!("state.{}.derivative", s.name);
                let partials = (0..coef.slots.len())
                    .map(|k| {
                        let d = coef.partial(k).map_err(|e| {
                            bad(
                                field.clone(),
                                format!("cannot be differentiated twice: {e}"),
                            )
                        })?;
                        Ok((coef.slots[k], d))
                    })
                    .collect::<Result<Vec<_>>>()?;
                row.push((
                    *slot,
                    Term {
                        value: coef.clone(),
                        partials,
                    },
                ));
            }
            rows.push(row);
        }
        Some(rows)
    } else {
        None
    };
    Ok(Compiled {
        n_states: nx,
        n_inputs: nu,
        has_term,
        n_params: eq.parameters.len(),
        derivatives,
        outputs,
        starts,
        affine,
        features,
    })
}
