//! The camera registration a configuration includes (`calibration.file`): the file `register`
//! writes, read and checked like the configuration itself. A value that is missing, not a
//! number, NaN or out of range is one `ConfigError` naming the file and the key, and the stack
//! does not start on it.

use std::path::Path;

use crate::file;
use crate::read::Document;
use crate::{ConfigError, ConfigErrorKind, Registration};

/// The table `register` writes its result under.
pub const SECTION: &str = "registration";

/// Reads the registration at `path` (from the working directory); refuses one whose
/// reprojection error exceeds `max_rms_error_px`.
pub fn load(path: &str, max_rms_error_px: f64) -> Result<Registration, ConfigError> {
    let text = std::fs::read_to_string(Path::new(path))
        .map_err(|e| ConfigError::new(ConfigErrorKind::Io, "calibration.file", path, e))?;
    parse(&text, max_rms_error_px).map_err(|e| ConfigError {
        key: format!("calibration.file {path}: {}", e.key),
        ..e
    })
}

/// A registration file's text, checked.
pub fn parse(text: &str, max_rms_error_px: f64) -> Result<Registration, ConfigError> {
    let mut doc = Document::parse(text)?;
    let f: file::Registration = doc.section(SECTION)?;
    let s = doc.rules(SECTION);
    macro_rules! check {
        ($rule:ident ( $key:ident $(, $arg:expr)* )) => {
            s.$rule(stringify!($key), f.$key $(, $arg)*)?
        };
    }
    let rms_px = check!(float(rms_px, 0.0, 1e3));
    if rms_px > max_rms_error_px {
        return Err(s.inconsistent(
            "rms_px",
            rms_px,
            format!("exceeds calibration.max_rms_error_px {max_rms_error_px}: register again"),
        ));
    }
    let rotation: [f64; 3] = check!(coords(camera_rotation_rad, 2.0 * std::f64::consts::PI));
    Ok(Registration {
        poses: check!(int(poses, 3, 10_000)),
        rms_px,
        camera: calibration::Pinhole {
            focal_px: check!(float(focal_px, 1.0, 1e6)),
            principal: check!(coords(principal_px, 1e5)),
            centre: check!(coords(camera_in_table_m, 10.0)),
            rotation,
        },
    })
}

/// The file's text for a registration (what `register` writes): the figures, then the values
/// the stack reads back.
pub fn to_toml(r: &Registration, comment: &str) -> String {
    let c = &r.camera;
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out = String::new();
    for line in comment.lines() {
        out.push_str(&format!("# {line}\n"));
    }
    out.push_str(&format!(
        "[{SECTION}]\nposes = {}\nrms_px = {:?}\nfocal_px = {:?}\nprincipal_px = [{}]\n\
         camera_in_table_m = [{}]\ncamera_rotation_rad = [{}]\n",
        r.poses,
        r.rms_px,
        c.focal_px,
        list(&c.principal),
        list(&c.centre),
        list(&c.rotation)
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn registration() -> Registration {
        Registration {
            poses: 12,
            rms_px: 0.2,
            camera: calibration::Pinhole {
                focal_px: 1600.0,
                principal: [320.0, 240.0],
                centre: [0.01, 0.0, 0.6],
                rotation: [3.1, 0.0, 0.03],
            },
        }
    }

    #[test]
    fn what_register_writes_reads_back() {
        let r = registration();
        let text = to_toml(&r, "written by a test\nsecond line");
        assert!(text.starts_with("# written by a test\n# second line\n[registration]"));
        assert_eq!(parse(&text, 1.0).unwrap(), r);
    }

    #[test]
    fn a_nan_a_missing_key_or_a_poor_fit_is_one_clear_error() {
        let text = to_toml(&registration(), "");
        let nan = text.replace("camera_in_table_m = [0.01,", "camera_in_table_m = [nan,");
        let e = parse(&nan, 1.0).unwrap_err();
        assert_eq!(
            (e.kind, e.key.as_str()),
            (
                ConfigErrorKind::OutOfRange,
                "registration.camera_in_table_m"
            )
        );
        let missing = text.replace("focal_px = 1600.0\n", "");
        assert_eq!(
            parse(&missing, 1.0).unwrap_err().kind,
            ConfigErrorKind::Missing
        );
        let poor = parse(&text, 0.1).unwrap_err();
        assert_eq!(
            (poor.kind, poor.key.as_str()),
            (ConfigErrorKind::Inconsistent, "registration.rms_px")
        );
        let e = load("no/such/registration.toml", 1.0).unwrap_err();
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Io, "calibration.file")
        );
    }
}
