//! Plant files: units convert, defaults round-trip, bad keys, units and values are refused
//! naming the key or field.

use std::path::Path;
use sysid_core::gimbal::{TwinParams, IN_LB};
use sysid_io::{parse_plant, plant_toml, IoError, KEYS};

fn parse(text: &str) -> Result<TwinParams, IoError> {
    parse_plant(text, Path::new("test.toml"))
}

fn error(text: &str) -> String {
    parse(text).unwrap_err().to_string()
}

#[test]
fn thesis_units_and_bare_si_numbers_are_read() {
    let p = parse(
        r#"
        sample_rate = "2.5 kHz"
        [gimbal]
        inertia = "1.6125 in*lb*s^2"
        spring = "203 in-lb/rad"
        inductance = "4.23 mH"
        gyro_wn = "100 Hz"
        resistance = 10
        [stops]
        angle = "5 deg"
        "#,
    )
    .unwrap();
    let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-12;
    assert!(close(p.sample_rate, 2500.0));
    assert!(close(p.gimbal.inertia, 1.6125 * IN_LB));
    assert!(close(p.gimbal.spring, 203.0 * IN_LB));
    assert!(close(p.gimbal.inductance, 4.23e-3));
    assert!(close(p.gimbal.gyro_wn, 200.0 * std::f64::consts::PI));
    assert_eq!(p.gimbal.resistance, 10.0);
    assert!(close(p.stops.angle, 5f64.to_radians()));
    // Keys left out keep their defaults.
    assert_eq!(p.friction, TwinParams::default().friction);
}

#[test]
fn an_empty_file_is_the_defaults_and_the_written_file_reads_back_exactly() {
    assert_eq!(parse("").unwrap(), TwinParams::default());
    for p in [TwinParams::default(), TwinParams::linear()] {
        assert_eq!(parse(&plant_toml(&p)).unwrap(), p);
    }
}

#[test]
fn the_shipped_example_is_the_defaults() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/plant.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(parse(&text).unwrap(), TwinParams::default());
    assert_eq!(
        text,
        plant_toml(&TwinParams::default()),
        "regenerate with `gimbal-sysid plant show --toml`"
    );
    for k in KEYS {
        let name = k.path.rsplit('.').next().unwrap();
        assert!(text.contains(&format!("\n{name} = ")), "{} missing", k.path);
    }
}

#[test]
fn unknown_keys_and_sections_are_named() {
    let e = error("[gimbal]\ninertial = 1.0\n");
    assert!(
        e.contains("`gimbal.inertial`") && e.contains("unknown key"),
        "{e}"
    );
    assert!(e.contains("gimbal.inertia"), "lists the known keys: {e}");
    let e = error("[gyro]\nwn = 1.0\n");
    assert!(
        e.contains("`gyro.wn`") && e.contains("no such section"),
        "{e}"
    );
    let e = error("colour = 1\n");
    assert!(e.contains("`colour`"), "{e}");
}

#[test]
fn unknown_units_and_units_of_the_wrong_kind_are_named() {
    let e = error("[gimbal]\ninductance = \"4.23 furlongs\"\n");
    assert!(
        e.contains("`gimbal.inductance`") && e.contains("furlongs"),
        "{e}"
    );
    let e = error("[gimbal]\ninertia = \"1.6 in-lb\"\n");
    assert!(
        e.contains("`gimbal.inertia`") && e.contains("kg*m^2"),
        "{e}"
    );
    let e = error("[gimbal]\ngyro_wn = \"628\"\n");
    assert!(e.contains("`gimbal.gyro_wn`"), "{e}");
    let e = error("[stops]\nenabled = \"yes\"\n");
    assert!(
        e.contains("`stops.enabled`") && e.contains("true or false"),
        "{e}"
    );
    let e = error("substeps = -3\n");
    assert!(e.contains("`substeps`"), "{e}");
}

#[test]
fn impossible_values_name_the_field() {
    let e = error("[gimbal]\ninertia = \"-1.6 in*lb*s^2\"\n");
    assert!(
        e.contains("gimbal.inertia") && e.contains("positive"),
        "{e}"
    );
    let e = error("[sensor]\ndelay_samples = 2\n");
    assert!(e.contains("sensor.delay_samples"), "{e}");
    let e = error("[gimbal\n");
    assert!(e.contains("test.toml"), "{e}");
}
