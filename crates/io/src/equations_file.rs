//! Equations files: a grey-box model written as TOML (see [`sysid_core::equations`]), and
//! the templates shipped with the program.
//!
//! ```toml
//! format = "gimbal-sysid-equations"
//! format_version = 1
//! name = "first-order lag"
//! [[input]]
//! name = "u"
//! [[parameter]]
//! name = "tau"
//! value = 0.5
//! min = 0
//! free = true
//! [[state]]
//! name = "x"
//! derivative = "(u - x)/tau"
//! [[output]]
//! name = "y"
//! equation = "x"
//! ```

use crate::error::IoError;
use std::path::Path;
use sysid_core::equations::{EquationModel, Equations};

/// The value of the `format` key.
pub const EQUATIONS_FORMAT: &str = "gimbal-sysid-equations";
/// The layout version this reader takes.
pub const EQUATIONS_VERSION: u32 = 1;

/// The shipped templates: name, one line on what it is, the file's text.
pub const TEMPLATES: &[(&str, &str, &str)] = &[
    (
        "gimbal",
        "the thesis's gimbal: current loop, mechanics, gyro (the built-in physics model)",
        include_str!("../templates/gimbal.toml"),
    ),
    (
        "dc-motor",
        "a DC motor with viscous and smoothed Coulomb friction",
        include_str!("../templates/dc-motor.toml"),
    ),
    (
        "cascaded-tanks",
        "two cascaded tanks with Torricelli outflow and overflow (the benchmark's physics)",
        include_str!("../templates/cascaded-tanks.toml"),
    ),
    (
        "coupled-drives",
        "coupled electric drives: motor lag, belt resonance, a sign-blind speed counter",
        include_str!("../templates/coupled-drives.toml"),
    ),
    (
        "duffing",
        "a Duffing oscillator (a mass on a cubic spring, as the Silverbox circuit)",
        include_str!("../templates/duffing.toml"),
    ),
];

/// Reads an equations file, or a template by its name (`template:NAME`).
pub fn read_equations(path: &Path) -> Result<Equations, IoError> {
    if let Some(name) = path.to_str().and_then(|p| p.strip_prefix("template:")) {
        return template(name);
    }
    let text = std::fs::read_to_string(path).map_err(|e| IoError::open(path, e))?;
    parse_equations(&text, path)
}

/// A shipped template by name.
pub fn template(name: &str) -> Result<Equations, IoError> {
    parse_equations(template_text(name)?, Path::new(&format!("template:{name}")))
}

/// A shipped template's file text by name.
pub fn template_text(name: &str) -> Result<&'static str, IoError> {
    TEMPLATES
        .iter()
        .find(|t| t.0 == name)
        .map(|t| t.2)
        .ok_or_else(|| IoError::EquationsFile {
            file: format!("template:{name}").into(),
            reason: format!(
                "no such template; there are {}",
                TEMPLATES.iter().map(|t| t.0).collect::<Vec<_>>().join(", ")
            ),
        })
}

/// Parses equations-file text (`file` names it in errors) and checks the equations: every
/// name declared, every expression parsed and differentiable.
pub fn parse_equations(text: &str, file: &Path) -> Result<Equations, IoError> {
    let bad = |reason: String| IoError::EquationsFile {
        file: file.to_path_buf(),
        reason,
    };
    let equations: Equations = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
    match (equations.format.as_deref(), equations.format_version) {
        (Some(EQUATIONS_FORMAT), Some(v)) if v <= EQUATIONS_VERSION => {}
        (Some(EQUATIONS_FORMAT), Some(v)) => {
            return Err(bad(format!(
                "format_version {v} is newer than this program reads ({EQUATIONS_VERSION})"
            )))
        }
        (Some(EQUATIONS_FORMAT), None) => {
            return Err(bad(format!(
                "no `format_version`; this layout is `format_version = {EQUATIONS_VERSION}`"
            )))
        }
        (other, _) => {
            return Err(bad(format!(
                "`format` is {}; an equations file starts `format = \"{EQUATIONS_FORMAT}\"`",
                other.map_or("missing".into(), |f| format!("`{f}`"))
            )))
        }
    }
    EquationModel::physics_only(equations.clone()).map_err(|e| IoError::data(file, e))?;
    Ok(equations)
}
