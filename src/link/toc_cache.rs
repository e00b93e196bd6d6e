//! The TOC cache on disk: crazyflie-lib's `TocCache`, one file per key. The lib builds the key
//! from its cache-format version and the TOC's CRC-32 (`crtp_utils.rs::fetch_toc`), which the
//! firmware computes over the layout of its table (`log.c`, `param.c`), so a drone running a
//! firmware seen before skips the TOC download (hundreds of request/reply pairs) and a
//! changed firmware is fetched afresh.
//!
//! Where: `$CFSWARM_TOC_CACHE` if set (`off` disables the cache), else
//! `$XDG_CACHE_HOME/cfswarm/toc`, else `~/.cache/cfswarm/toc`. A cache that cannot be read or
//! written is no cache: connect then fetches the TOC as without one. Files are written to a
//! temporary name and renamed, so concurrent connects never read half a file.

use std::path::{Path, PathBuf};

use crazyflie_lib::TocCache;

/// The environment variable that moves (or, with `off`, disables) the cache.
pub const ENV: &str = "CFSWARM_TOC_CACHE";

/// A directory of cached TOCs (or none).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DiskTocCache {
    dir: Option<PathBuf>,
}

impl DiskTocCache {
    /// A cache in `dir` (created on first store).
    pub fn at(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: Some(dir.into()),
        }
    }

    /// No cache.
    pub fn disabled() -> Self {
        Self { dir: None }
    }

    /// The user's cache, from the environment (see the module documentation).
    pub fn from_env() -> Self {
        Self {
            dir: default_dir(
                std::env::var_os(ENV).map(PathBuf::from),
                std::env::var_os("XDG_CACHE_HOME").map(PathBuf::from),
                std::env::var_os("HOME").map(PathBuf::from),
            ),
        }
    }

    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    fn path(&self, key: &[u8]) -> Option<PathBuf> {
        let name: String = key.iter().map(|b| format!("{b:02x}")).collect();
        Some(self.dir.as_ref()?.join(format!("{name}.json")))
    }
}

fn default_dir(
    explicit: Option<PathBuf>,
    xdg: Option<PathBuf>,
    home: Option<PathBuf>,
) -> Option<PathBuf> {
    if let Some(p) = explicit {
        return (p.as_os_str() != "off" && !p.as_os_str().is_empty()).then_some(p);
    }
    if let Some(x) = xdg.filter(|x| x.is_absolute()) {
        return Some(x.join("cfswarm").join("toc"));
    }
    home.map(|h| h.join(".cache").join("cfswarm").join("toc"))
}

impl TocCache for DiskTocCache {
    fn get_toc(&self, key: &[u8]) -> Option<String> {
        let text = std::fs::read_to_string(self.path(key)?).ok()?;
        // A damaged entry is a miss (the lib would fail the connect on bad JSON).
        serde_json::from_str::<serde_json::Value>(&text).ok()?;
        Some(text)
    }

    fn store_toc(&self, key: &[u8], toc: &str) {
        let Some(path) = self.path(key) else {
            return;
        };
        let Some(dir) = path.parent() else {
            return;
        };
        if std::fs::create_dir_all(dir).is_err() {
            return;
        }
        let tmp = dir.join(format!(
            ".{}.{}.tmp",
            path.file_name().and_then(|n| n.to_str()).unwrap_or("toc"),
            std::process::id()
        ));
        if std::fs::write(&tmp, toc).is_ok() && std::fs::rename(&tmp, &path).is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directory_follows_xdg_then_home_and_can_be_turned_off() {
        let p = |s: &str| Some(PathBuf::from(s));
        assert_eq!(default_dir(p("/c"), p("/x"), p("/h")), p("/c"));
        assert_eq!(default_dir(p("off"), p("/x"), p("/h")), None);
        assert_eq!(default_dir(None, p("/x"), p("/h")), p("/x/cfswarm/toc"));
        assert_eq!(
            default_dir(None, p("rel"), p("/h")),
            p("/h/.cache/cfswarm/toc")
        );
        assert_eq!(default_dir(None, None, None), None);
    }

    #[test]
    fn stores_and_finds_by_key_and_ignores_damage() {
        let dir = std::env::temp_dir().join(format!("cfswarm-toc-{}", std::process::id()));
        let c = DiskTocCache::at(&dir);
        assert_eq!(c.get_toc(&[1, 2, 3]), None);
        c.store_toc(&[1, 2, 3], r#"{"a.b":[0,"U8"]}"#);
        assert_eq!(
            c.get_toc(&[1, 2, 3]).as_deref(),
            Some(r#"{"a.b":[0,"U8"]}"#)
        );
        assert_eq!(c.get_toc(&[1, 2, 4]), None);
        std::fs::write(dir.join("010204.json"), "{trunc").unwrap();
        assert_eq!(c.get_toc(&[1, 2, 4]), None);
        assert_eq!(DiskTocCache::disabled().get_toc(&[1, 2, 3]), None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
