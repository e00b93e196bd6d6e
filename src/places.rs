//! Where cfswarm keeps the user's own files, by the XDG base directories (via the `dirs`
//! crate; on Linux `$XDG_CONFIG_HOME` else `~/.config`, `$XDG_DATA_HOME` else
//! `~/.local/share`):
//!
//! - user profiles: `<config>/cfswarm/profiles/NAME.toml`, so `cfswarm fly lab-a` finds
//!   `lab-a.toml` there when no such file is in the working directory;
//! - the key map: `<config>/cfswarm/keys.toml` ([`crate::ui::keymap`]);
//! - flight logs when no `--log-dir` is given and the profile keeps the default `logs`
//!   directory: `./logs` inside a project checkout (where it exists), else
//!   `<data>/cfswarm/logs`, so a console started from any directory does not litter it.
//!
//! The TOC cache follows the same convention in [`crate::link::toc_cache`].

use std::path::{Path, PathBuf};

/// `<config>/cfswarm`, if the platform has a config directory.
pub fn config_dir() -> Option<PathBuf> {
    dirs::config_dir().map(|d| d.join("cfswarm"))
}

/// `<config>/cfswarm/profiles`.
pub fn user_profiles_dir() -> Option<PathBuf> {
    config_dir().map(|d| d.join("profiles"))
}

/// The profile a command-line argument names: the path itself if it exists (or names a
/// directory part, or has an extension other than a bare name), else the user's profile
/// `NAME` or `NAME.toml`. Returns the argument unchanged when nothing better is found, so the
/// error names what was given (and [`user_profile_hint`] says where else it looked).
pub fn resolve_profile(arg: &Path) -> PathBuf {
    if arg.exists() || arg.components().count() != 1 {
        return arg.to_path_buf();
    }
    if let Some(dir) = user_profiles_dir() {
        let name = arg.to_string_lossy();
        for candidate in [dir.join(&*name), dir.join(format!("{name}.toml"))] {
            if candidate.is_file() {
                return candidate;
            }
        }
    }
    arg.to_path_buf()
}

/// Where a bare profile name was also looked for, for an error message.
pub fn user_profile_hint(arg: &Path) -> Option<String> {
    if arg.exists() || arg.components().count() != 1 {
        return None;
    }
    user_profiles_dir().map(|d| {
        format!(
            "not found here nor as {}",
            d.join(format!("{}.toml", arg.to_string_lossy())).display()
        )
    })
}

/// The directory a flight's log goes to. `explicit` (`--log-dir`) wins; a profile's own
/// `[record] dir` other than the default `logs` is used as written; the default is `./logs`
/// when that directory exists (a project checkout keeps one), else the user's data directory.
pub fn log_dir(explicit: Option<&Path>, profile_dir: &Path) -> PathBuf {
    if let Some(d) = explicit {
        return d.to_path_buf();
    }
    if profile_dir != Path::new("logs") || Path::new("logs").is_dir() {
        return profile_dir.to_path_buf();
    }
    dirs::data_dir()
        .map(|d| d.join("cfswarm").join("logs"))
        .unwrap_or_else(|| profile_dir.to_path_buf())
}
