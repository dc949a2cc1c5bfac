//! The shipped configuration with a test's edits, made by key on the TOML document
//! (`toml_edit`), for the tests that start processes with `--config` and those that want the
//! validated config. An edit of a key the shipped file does not have fails the test: the key
//! it meant has moved or been renamed.

use std::path::{Path, PathBuf};

use stack_config::{DEFAULT_TOML, StackConfig};
use toml_edit::{DocumentMut, Item, Value};

/// The workspace root (a test runs in its crate's folder).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shipped models, by absolute path (a test's processes may run from anywhere).
pub fn models_dir() -> PathBuf {
    repo_root().join("models")
}

/// A configuration being edited: the shipped defaults on the namespace of a test.
#[derive(Clone)]
pub struct TestConfig {
    doc: DocumentMut,
}

impl TestConfig {
    /// The defaults with iceoryx2 namespace `namespace` (tests run side by side, and the
    /// leftover-file check of the suite knows theirs by the `t_` prefix).
    pub fn new(namespace: &str) -> Self {
        let doc = DEFAULT_TOML
            .parse::<DocumentMut>()
            .expect("the shipped configuration is TOML");
        Self { doc }.set("ipc.namespace", namespace)
    }

    /// Sets `key` (`table.key`) to `value`, keeping the line's comment.
    pub fn set(mut self, key: &str, value: impl Into<Value>) -> Self {
        let (table, name) = key
            .split_once('.')
            .unwrap_or_else(|| panic!("{key:?}: a key is table.key"));
        let slot = self
            .doc
            .get_mut(table)
            .and_then(Item::as_table_like_mut)
            .and_then(|t| t.get_mut(name))
            .and_then(Item::as_value_mut)
            .unwrap_or_else(|| panic!("the shipped configuration has no key {key}"));
        let mut value = value.into();
        *value.decor_mut() = slot.decor().clone();
        *slot = value;
        self
    }

    /// Sets `key` to an array of numbers (a coordinate, say).
    pub fn set_numbers(self, key: &str, numbers: &[f64]) -> Self {
        let array: toml_edit::Array = numbers.iter().copied().collect();
        self.set(key, array)
    }

    /// The PSMs' streamer ports on loopback (`arm.left_listen`, `arm.right_listen`): each test
    /// that runs a robot link has its own.
    pub fn ports(self, ports: [u16; 2]) -> Self {
        self.set("arm.left_listen", format!("127.0.0.1:{}", ports[0]))
            .set("arm.right_listen", format!("127.0.0.1:{}", ports[1]))
    }

    /// The shipped models by absolute path.
    pub fn shipped_models(self) -> Self {
        let models = models_dir().to_string_lossy().into_owned();
        self.set("perception.models_dir", models)
    }

    pub fn namespace(&self) -> &str {
        self.doc["ipc"]["namespace"].as_str().unwrap_or_default()
    }

    pub fn text(&self) -> String {
        self.doc.to_string()
    }

    /// The validated configuration.
    pub fn config(&self) -> StackConfig {
        StackConfig::from_toml_str(&self.text())
            .unwrap_or_else(|e| panic!("the test's configuration is refused: {e}"))
    }

    /// Writes it into a temporary folder of its own, removed with the returned file.
    pub fn written(&self) -> ConfigFile {
        let dir = crate::temp_dir(self.namespace());
        let path = self.write_in(dir.path());
        ConfigFile { _dir: dir, path }
    }

    /// Writes it to `dir/<namespace>.toml`; returns the path.
    pub fn write_in(&self, dir: &Path) -> PathBuf {
        let path = dir.join(format!("{}.toml", self.namespace()));
        std::fs::write(&path, self.text())
            .unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
        path
    }
}

/// A test's configuration file, removed (with its folder) when dropped; it derefs to its path.
pub struct ConfigFile {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

impl ConfigFile {
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl std::ops::Deref for ConfigFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<std::ffi::OsStr> for ConfigFile {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.path.as_os_str()
    }
}

impl AsRef<Path> for ConfigFile {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edits_land_on_their_keys() {
        let c = TestConfig::new("t_config_edit")
            .ports([48900, 48901])
            .set("world.tier", 4)
            .set("camera.rate_hz", 100.0)
            .config();
        assert_eq!(c.ipc.namespace, "t_config_edit");
        assert_eq!(c.arm.left_listen.port(), 48900);
        assert_eq!(c.arm.right_listen.port(), 48901);
        assert_eq!(c.world.tier, 4);
        assert_eq!(c.camera.rate_hz, 100.0);
    }

    #[test]
    fn a_written_file_reads_back_and_goes_with_its_guard() {
        let file = TestConfig::new("t_config_file")
            .set("world.seed", 7)
            .written();
        assert_eq!(StackConfig::load(&file).unwrap().world.seed, 7);
        let path = file.path().to_path_buf();
        drop(file);
        assert!(!path.exists(), "{} was left behind", path.display());
    }

    #[test]
    #[should_panic(expected = "has no key world.tierr")]
    fn a_key_the_shipped_file_lacks_fails() {
        let _ = TestConfig::new("t_config_typo").set("world.tierr", 4);
    }
}
