//! The rules serde cannot state, checked on one table after it is read: ranges, formats and
//! array lengths. Each error shows the value as the file wrote it.

use std::net::SocketAddr;

use dvrk::link::StreamerAddr;

use bus::messages::{FRAME_HEIGHT, FRAME_WIDTH, PixelPoint};

use crate::file::{Int, Num};
use crate::read::Document;
use crate::{ConfigError, ConfigErrorKind};

pub(crate) struct Rules<'a> {
    doc: &'a Document,
    section: &'static str,
}

impl Document {
    pub fn rules(&self, section: &'static str) -> Rules<'_> {
        Rules { doc: self, section }
    }
}

impl Rules<'_> {
    fn key(&self, name: &str) -> String {
        format!("{}.{name}", self.section)
    }

    fn error(&self, kind: ConfigErrorKind, name: &str, rule: impl ToString) -> ConfigError {
        let value = self.doc.written(&[self.section, name]);
        ConfigError::new(kind, &self.key(name), value, rule)
    }

    /// A rule across keys, broken: `value` as the rule sees it.
    pub fn inconsistent(
        &self,
        name: &str,
        value: impl ToString,
        rule: impl ToString,
    ) -> ConfigError {
        ConfigError::new(ConfigErrorKind::Inconsistent, &self.key(name), value, rule)
    }

    pub fn float(&self, name: &str, x: Num, min: f64, max: f64) -> Result<f64, ConfigError> {
        let Num(x) = x;
        if !x.is_finite() || x < min || x > max {
            return Err(self.error(
                ConfigErrorKind::OutOfRange,
                name,
                format!("must be a finite number in [{min}, {max}]"),
            ));
        }
        Ok(x)
    }

    /// An integer in [min, max], as the type the stack uses it as.
    pub fn int<T: TryFrom<i64>>(
        &self,
        name: &str,
        i: Int,
        min: i64,
        max: i64,
    ) -> Result<T, ConfigError> {
        let out_of_range = || {
            self.error(
                ConfigErrorKind::OutOfRange,
                name,
                format!("must be an integer in [{min}, {max}]"),
            )
        };
        let Int(i) = i;
        if i < min || i > max {
            return Err(out_of_range());
        }
        T::try_from(i).map_err(|_| out_of_range())
    }

    /// A short name of lowercase letters, digits and underscores (safe in file names).
    pub fn identifier(&self, name: &str, text: String) -> Result<String, ConfigError> {
        let ok = !text.is_empty()
            && text.len() <= 32
            && text
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_');
        if !ok {
            return Err(ConfigError::new(
                ConfigErrorKind::OutOfRange,
                &self.key(name),
                format!("{text:?}"),
                "must be 1 to 32 characters of a-z, 0-9 and _",
            ));
        }
        Ok(text)
    }

    pub fn socket_addr(&self, name: &str, text: String) -> Result<SocketAddr, ConfigError> {
        text.parse().map_err(|_| {
            self.error(
                ConfigErrorKind::OutOfRange,
                name,
                "must be an address \"ip:port\"",
            )
        })
    }

    pub fn streamer_addr(&self, name: &str, text: String) -> Result<StreamerAddr, ConfigError> {
        text.parse().map_err(|e: dvrk::link::StreamerAddrError| {
            self.error(
                ConfigErrorKind::OutOfRange,
                name,
                format!("must be the streamer's address \"ip\" or \"ip:port\" ({e})"),
            )
        })
    }

    /// Two ROS names, left then right: each a letter, then letters, digits and underscores
    /// (a topic's namespace, `PSM1`), and not the same.
    pub fn ros_names(&self, name: &str, v: Vec<String>) -> Result<[String; 2], ConfigError> {
        let rule = "must be two different ROS names, left then right (letters, digits, '_', a letter first)";
        let ros_name = |n: &String| {
            n.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
                && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        };
        match <[String; 2]>::try_from(v) {
            Ok(pair) if pair.iter().all(ros_name) && pair[0] != pair[1] => Ok(pair),
            _ => Err(self.error(ConfigErrorKind::OutOfRange, name, rule)),
        }
    }

    /// Exactly N finite numbers, each within [-limit, limit].
    pub fn coords<const N: usize>(
        &self,
        name: &str,
        v: Vec<Num>,
        limit: f64,
    ) -> Result<[f64; N], ConfigError> {
        self.numbers(name, None, &v, limit)
    }

    /// [`Self::coords`] of the key `name`, or of its element `item` where it is a list of arrays.
    fn numbers<const N: usize>(
        &self,
        name: &str,
        item: Option<usize>,
        v: &[Num],
        limit: f64,
    ) -> Result<[f64; N], ConfigError> {
        let error = |kind, rule: String| {
            let written = self
                .doc
                .value(&[self.section, name])
                .and_then(|list| match item {
                    Some(i) => list.get(i),
                    None => Some(list),
                })
                .map_or_else(|| "(missing)".into(), ToString::to_string);
            ConfigError::new(kind, &self.key(name), written, rule)
        };
        let out: [f64; N] = <[Num; N]>::try_from(v)
            .map_err(|_| {
                error(
                    ConfigErrorKind::WrongType,
                    format!(
                        "expected an array of {N} numbers, found {} elements",
                        v.len()
                    ),
                )
            })?
            .map(|Num(x)| x);
        if out.iter().any(|x| !x.is_finite() || x.abs() > limit) {
            return Err(error(
                ConfigErrorKind::OutOfRange,
                format!("coordinates must be finite and within [-{limit}, {limit}]"),
            ));
        }
        Ok(out)
    }

    /// A point inside the 640x480 image.
    pub fn image_point(&self, name: &str, v: Vec<Num>) -> Result<PixelPoint, ConfigError> {
        let [x, y] = self.coords(name, v, f64::MAX)?;
        if !(0.0..FRAME_WIDTH as f64).contains(&x) || !(0.0..FRAME_HEIGHT as f64).contains(&y) {
            return Err(self.error(
                ConfigErrorKind::OutOfRange,
                name,
                format!("must lie inside the {FRAME_WIDTH}x{FRAME_HEIGHT} image"),
            ));
        }
        Ok(PixelPoint::new(x as f32, y as f32))
    }

    /// A list of finite [x, y] pairs.
    pub fn points(&self, name: &str, v: Vec<Vec<Num>>) -> Result<Vec<[f64; 2]>, ConfigError> {
        v.iter()
            .enumerate()
            .map(|(i, p)| self.numbers(name, Some(i), p, f64::MAX))
            .collect()
    }
}
