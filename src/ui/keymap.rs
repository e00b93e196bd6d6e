//! The operator's own key map: a `keys.toml` that rebinds commands of the live and review
//! key tables ([`super::key_tables`]). Found at `--keys FILE`, else in the user's config
//! directory (`$XDG_CONFIG_HOME/cfswarm/keys.toml`, `~/.config/cfswarm/keys.toml` on Linux).
//!
//! ```toml
//! [live]
//! take_off = "T"              # one key
//! land = ["l", "End"]         # or several
//! [review]
//! play = "p"
//! ```
//!
//! Rules, each an error naming the file, the line, the command and the reason: the sections
//! are `live` and `review`; a command is one the table has (unknown names get the near ones);
//! keys are written as on screen (`space`, `Tab`, `S-Tab`, `Esc`, `Enter`, arrows `Up`/`↑`,
//! `F1`, `Ctrl-x`, `Alt-x`, or one character; Shift is the upper-case letter); no key may
//! end up on two commands; STOP ALL stays on exactly one key; drone selection by digit and
//! Ctrl-C (quit, twice to leave) are fixed. Commands the file does not name keep their keys.
//!
//! The tables are built once per process and live for it (leaked, a few kB), so the key
//! dispatcher, the bar and the `?` overlay keep reading `&'static` tables.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crossterm::event::{KeyCode, KeyModifiers};

use super::key_tables::{LIVE_KEYS, REVIEW_KEYS};
use super::keys::{KeyBinding, KeyCommand, KeySpec};
use crate::mission::snapshot::Action;

/// The key tables in force: the built-in ones, or the operator's map applied to them.
#[derive(Clone, Copy, Debug)]
pub struct KeyTables {
    pub live: &'static [KeyBinding],
    pub review: &'static [KeyBinding],
    /// The file the map came from; `None` for the built-in tables.
    pub source: Option<&'static Path>,
}

impl KeyTables {
    /// The built-in tables.
    pub const fn builtin() -> Self {
        Self {
            live: LIVE_KEYS,
            review: REVIEW_KEYS,
            source: None,
        }
    }
}

/// A key map that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyMapError {
    #[error("{file}: cannot read the key map: {source}")]
    Read {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: not valid TOML: {message}")]
    Syntax { file: String, message: String },
    #[error("{file}: {}", problems.join(&format!("\n{file}: ")))]
    Invalid { file: String, problems: Vec<String> },
}

static ACTIVE: OnceLock<KeyTables> = OnceLock::new();

/// Put `tables` in force for the rest of the process (the first call wins; later calls are
/// ignored, so a screen never changes its keys under the operator).
pub fn install(tables: KeyTables) {
    let _ = ACTIVE.set(tables);
}

/// The tables in force.
pub fn active() -> KeyTables {
    ACTIVE.get().copied().unwrap_or(KeyTables::builtin())
}

/// Where the user's key map lives when no `--keys` is given (it may not exist).
pub fn default_path() -> Option<PathBuf> {
    crate::places::config_dir().map(|d| d.join("keys.toml"))
}

/// The tables for an explicit `--keys FILE` (must exist), else the user's file if there is
/// one, else the built-in tables.
pub fn resolve(explicit: Option<&Path>) -> Result<KeyTables, KeyMapError> {
    match explicit {
        Some(p) => load(p),
        None => match default_path().filter(|p| p.is_file()) {
            Some(p) => load(&p),
            None => Ok(KeyTables::builtin()),
        },
    }
}

/// Read and apply the key map in `path`.
pub fn load(path: &Path) -> Result<KeyTables, KeyMapError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| KeyMapError::Read {
        file: file.clone(),
        source,
    })?;
    let mut tables = parse(&text, &file)?;
    tables.source = Some(Box::leak(path.to_path_buf().into_boxed_path()));
    Ok(tables)
}

/// Apply the key map `text` (named `file` in messages) to the built-in tables.
pub fn parse(text: &str, file: &str) -> Result<KeyTables, KeyMapError> {
    let doc: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| KeyMapError::Syntax {
            file: file.to_string(),
            message: e.to_string(),
        })?;
    let mut problems = Vec::new();
    let mut out = KeyTables::builtin();
    for (section, value) in &doc {
        let base = match section.as_str() {
            "live" => LIVE_KEYS,
            "review" => REVIEW_KEYS,
            other => {
                problems.push(format!(
                    "{}: [{other}]: unknown section; expected [live] or [review]",
                    line_of(text, None, other)
                ));
                continue;
            }
        };
        let Some(entries) = value.as_table() else {
            problems.push(format!(
                "{}: {section}: expected a table of `command = \"key\"` lines",
                line_of(text, None, section)
            ));
            continue;
        };
        let table = apply(base, section, entries, text, &mut problems);
        if section == "live" {
            out.live = table;
        } else {
            out.review = table;
        }
    }
    if problems.is_empty() {
        Ok(out)
    } else {
        Err(KeyMapError::Invalid {
            file: file.to_string(),
            problems,
        })
    }
}

/// Commands whose keys are fixed.
fn is_fixed(b: &KeyBinding) -> bool {
    matches!(b.command, KeyCommand::SelectDigit | KeyCommand::Interrupt)
}

fn apply(
    base: &'static [KeyBinding],
    section: &str,
    entries: &toml::Table,
    text: &str,
    problems: &mut Vec<String>,
) -> &'static [KeyBinding] {
    let mut table: Vec<KeyBinding> = base.to_vec();
    let mut rebound = vec![false; table.len()];
    for (name, value) in entries {
        let at = line_of(text, Some(section), name);
        let Some(i) = table.iter().position(|b| b.id == name) else {
            let near = near_names(base, name);
            problems.push(format!(
                "{at}: {section}.{name}: unknown command{}",
                if near.is_empty() {
                    format!(
                        "; the [{section}] commands are {}",
                        base.iter()
                            .filter(|b| !is_fixed(b))
                            .map(|b| b.id)
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                } else {
                    format!("; did you mean {}?", near.join(" or "))
                }
            ));
            continue;
        };
        if is_fixed(&table[i]) {
            problems.push(format!(
                "{at}: {section}.{name}: this command's keys are fixed ({})",
                table[i].label
            ));
            continue;
        }
        let words: Vec<String> = match value {
            toml::Value::String(s) => vec![s.clone()],
            toml::Value::Array(a) if a.iter().all(|v| v.is_str()) => a
                .iter()
                .filter_map(|v| v.as_str().map(str::to_string))
                .collect(),
            _ => {
                problems.push(format!(
                    "{at}: {section}.{name}: expected a key (\"t\") or a list of keys ([\"t\", \"T\"])"
                ));
                continue;
            }
        };
        if words.is_empty() {
            problems.push(format!(
                "{at}: {section}.{name}: needs at least one key (a command cannot be unbound)"
            ));
            continue;
        }
        if table[i].command == KeyCommand::Send(Action::StopAll) && words.len() != 1 {
            problems.push(format!(
                "{at}: {section}.{name}: STOP ALL stays on exactly one key, got {}",
                words.len()
            ));
            continue;
        }
        let mut specs = Vec::new();
        for w in &words {
            match parse_key(w) {
                Ok(mut s) => specs.append(&mut s),
                Err(reason) => problems.push(format!("{at}: {section}.{name}: `{w}`: {reason}")),
            }
        }
        if specs.len() < words.len() {
            continue;
        }
        let label = words
            .iter()
            .map(|w| display(&parse_key(w).expect("parsed above")[0]))
            .collect::<Vec<_>>()
            .join(" ");
        let b = &mut table[i];
        b.keys = Vec::leak(specs);
        match b.command {
            KeyCommand::ExcludePrefix => {
                b.label = leak(format!("{label} 1-9"));
                b.bar = b.bar.map(|(_, t)| (leak(format!("{label} N")), t));
            }
            _ => {
                b.label = leak(label.clone());
                b.bar = b.bar.map(|(_, t)| (leak(label), t));
            }
        }
        rebound[i] = true;
    }
    split_groups(&mut table, &rebound);
    // No key on two commands (the built-in tables hold this; a map must too).
    for i in 0..table.len() {
        for j in 0..i {
            if let Some(k) = table[i].keys.iter().find(|k| table[j].keys.contains(k)) {
                let (a, b) = (table[j].id, table[i].id);
                let name = if rebound[i] { b } else { a };
                problems.push(format!(
                    "{}: {section}.{name}: `{}` is bound to both {a} and {b}",
                    line_of(text, Some(section), name),
                    display(k)
                ));
            }
        }
    }
    Vec::leak(table)
}

/// A row the overlay showed for a group (nudges, Tab/S-Tab) no longer names its keys once
/// one of the group is rebound: every member of such a group gets its own row and text.
fn split_groups(table: &mut [KeyBinding], rebound: &[bool]) {
    let mut i = 0;
    while i < table.len() {
        let head = i;
        let end = (i + 1..table.len())
            .find(|&j| table[j].in_overlay)
            .unwrap_or(table.len());
        if table[i].in_overlay && end > i + 1 && rebound[head..end].iter().any(|r| *r) {
            for b in &mut table[head..end] {
                b.in_overlay = true;
                b.help = alone_help(b);
            }
            table[head].label = leak(
                table[head]
                    .keys
                    .iter()
                    .map(display)
                    .collect::<Vec<_>>()
                    .join(" "),
            );
            table[head].bar = table[head].bar.map(|(_, t)| (table[head].label, t));
            for b in &mut table[head + 1..end] {
                b.label = leak(b.keys.iter().map(display).collect::<Vec<_>>().join(" "));
            }
            i = end;
            continue;
        }
        i += 1;
    }
}

/// The overlay text of a binding shown on its own row.
fn alone_help(b: &KeyBinding) -> &'static str {
    match b.command {
        KeyCommand::Nudge { dx_m, dy_m } => {
            let (d, axis) = if dx_m != 0.0 {
                (dx_m, 'x')
            } else {
                (dy_m, 'y')
            };
            leak(format!(
                "nudge the selected drone's target {d:+.1} m in {axis}"
            ))
        }
        KeyCommand::SelectNext => "select the next drone",
        KeyCommand::SelectPrev => "select the previous drone",
        _ => b.help,
    }
}

fn leak(s: String) -> &'static str {
    s.leak()
}

/// Up to three command names of `table` close to `name`.
fn near_names(table: &[KeyBinding], name: &str) -> Vec<String> {
    let mut scored: Vec<(f64, &str)> = table
        .iter()
        .filter(|b| !is_fixed(b))
        .map(|b| (strsim::jaro_winkler(name, b.id), b.id))
        .filter(|(s, _)| *s > 0.75)
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    scored
        .into_iter()
        .take(3)
        .map(|(_, n)| format!("`{n}`"))
        .collect()
}

/// `line N` of the first line that sets `key` (inside `[section]` when given).
fn line_of(text: &str, section: Option<&str>, key: &str) -> String {
    let mut in_section = section.is_none();
    for (n, raw) in text.lines().enumerate() {
        let l = raw.trim();
        if let Some(name) = l.strip_prefix('[').and_then(|r| r.split(']').next()) {
            let name = name.trim();
            if section.is_none() && name == key {
                return format!("line {}", n + 1);
            }
            in_section = section.is_some_and(|s| s == name);
            continue;
        }
        if in_section
            && section.is_some()
            && l.split('=').next().map(|k| k.trim().trim_matches('"')) == Some(key)
        {
            return format!("line {}", n + 1);
        }
    }
    "line ?".to_string()
}

/// A key as written in `keys.toml` → the specs it matches (a Ctrl letter matches both cases,
/// as terminals differ in what they report with Ctrl held).
pub fn parse_key(word: &str) -> Result<Vec<KeySpec>, String> {
    let w = word.trim();
    if w.is_empty() {
        return Err("empty key".into());
    }
    let lower = w.to_lowercase();
    for (prefix, m) in [
        ("ctrl-", KeyModifiers::CONTROL),
        ("c-", KeyModifiers::CONTROL),
        ("alt-", KeyModifiers::ALT),
        ("a-", KeyModifiers::ALT),
        ("m-", KeyModifiers::ALT),
    ] {
        if lower.starts_with(prefix) && w.chars().count() > prefix.len() {
            let rest = &w[prefix.len()..];
            let base = parse_key(rest)?;
            let code = base[0].code;
            if let KeyCode::Char(c) = code {
                if m == KeyModifiers::CONTROL && matches!(c, 'c' | 'C') {
                    return Err("Ctrl-C is fixed (quit; twice leaves at once)".into());
                }
                let mut out = vec![KeySpec { code, modifiers: m }];
                if c.is_ascii_alphabetic() {
                    let other = if c.is_ascii_lowercase() {
                        c.to_ascii_uppercase()
                    } else {
                        c.to_ascii_lowercase()
                    };
                    out.push(KeySpec {
                        code: KeyCode::Char(other),
                        modifiers: m,
                    });
                    out.sort_by_key(
                        |s| matches!(s.code, KeyCode::Char(c) if c.is_ascii_uppercase()),
                    );
                }
                return Ok(out);
            }
            return Ok(vec![KeySpec { code, modifiers: m }]);
        }
    }
    let mut chars = w.chars();
    if let (Some(c), None) = (chars.next(), chars.next()) {
        let code = match c {
            '↑' => KeyCode::Up,
            '↓' => KeyCode::Down,
            '←' => KeyCode::Left,
            '→' => KeyCode::Right,
            c if c.is_control() => return Err("a control character is not a key name".into()),
            c => KeyCode::Char(c),
        };
        return Ok(vec![KeySpec {
            code,
            modifiers: KeyModifiers::NONE,
        }]);
    }
    let code = match lower.as_str() {
        "space" => KeyCode::Char(' '),
        "tab" => KeyCode::Tab,
        "s-tab" | "shift-tab" | "backtab" => KeyCode::BackTab,
        "esc" | "escape" => KeyCode::Esc,
        "enter" | "return" => KeyCode::Enter,
        "backspace" => KeyCode::Backspace,
        "delete" | "del" => KeyCode::Delete,
        "insert" | "ins" => KeyCode::Insert,
        "home" => KeyCode::Home,
        "end" => KeyCode::End,
        "pageup" | "pgup" => KeyCode::PageUp,
        "pagedown" | "pgdn" => KeyCode::PageDown,
        "up" => KeyCode::Up,
        "down" => KeyCode::Down,
        "left" => KeyCode::Left,
        "right" => KeyCode::Right,
        f if f.starts_with('f') && f[1..].parse::<u8>().is_ok_and(|n| (1..=12).contains(&n)) => {
            KeyCode::F(f[1..].parse().expect("checked"))
        }
        _ => {
            return Err(
                "not a key; write one character, or space, Tab, S-Tab, Esc, Enter, Backspace, \
                 Delete, Insert, Home, End, PageUp, PageDown, Up, Down, Left, Right, F1-F12, \
                 with Ctrl- or Alt- in front if needed"
                    .into(),
            );
        }
    };
    Ok(vec![KeySpec {
        code,
        modifiers: KeyModifiers::NONE,
    }])
}

/// A key as the screen writes it.
pub fn display(spec: &KeySpec) -> String {
    let base = match spec.code {
        KeyCode::Char(' ') => "space".to_string(),
        KeyCode::Char(c) => c.to_string(),
        KeyCode::Tab => "Tab".into(),
        KeyCode::BackTab => "S-Tab".into(),
        KeyCode::Esc => "Esc".into(),
        KeyCode::Enter => "Enter".into(),
        KeyCode::Backspace => "Backspace".into(),
        KeyCode::Delete => "Delete".into(),
        KeyCode::Insert => "Insert".into(),
        KeyCode::Home => "Home".into(),
        KeyCode::End => "End".into(),
        KeyCode::PageUp => "PageUp".into(),
        KeyCode::PageDown => "PageDown".into(),
        KeyCode::Up => "↑".into(),
        KeyCode::Down => "↓".into(),
        KeyCode::Left => "←".into(),
        KeyCode::Right => "→".into(),
        KeyCode::F(n) => format!("F{n}"),
        other => format!("{other:?}"),
    };
    if spec.modifiers.contains(KeyModifiers::CONTROL) {
        format!("Ctrl-{base}")
    } else if spec.modifiers.contains(KeyModifiers::ALT) {
        format!("Alt-{base}")
    } else {
        base
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn find(t: &[KeyBinding], id: &str) -> KeyBinding {
        *t.iter().find(|b| b.id == id).unwrap()
    }

    #[test]
    fn every_binding_has_a_unique_command_name() {
        for t in [LIVE_KEYS, REVIEW_KEYS] {
            for (i, a) in t.iter().enumerate() {
                assert!(!a.id.is_empty());
                assert!(t[i + 1..].iter().all(|b| b.id != a.id), "{} twice", a.id);
            }
        }
    }

    #[test]
    fn a_rebound_command_takes_its_new_keys_and_the_others_keep_theirs() {
        let t = parse(
            "[live]\ntake_off = \"T\"\nland = [\"l\", \"End\"]\n",
            "k.toml",
        )
        .unwrap();
        let take_off = find(t.live, "take_off");
        assert_eq!(take_off.keys, parse_key("T").unwrap().as_slice());
        assert_eq!(take_off.label, "T");
        assert_eq!(take_off.bar.unwrap().0, "T");
        let land = find(t.live, "land");
        assert_eq!(land.keys.len(), 2);
        assert_eq!(land.label, "l End");
        assert_eq!(find(t.live, "quit").label, "q");
        assert!(std::ptr::eq(t.review, REVIEW_KEYS));
    }

    #[test]
    fn a_rebound_nudge_splits_its_overlay_group() {
        let t = parse("[live]\nnudge_left = \"a\"\n", "k.toml").unwrap();
        let rows: Vec<_> = t
            .live
            .iter()
            .filter(|b| matches!(b.command, KeyCommand::Nudge { .. }))
            .collect();
        assert_eq!(rows.len(), 4);
        assert!(rows.iter().all(|b| b.in_overlay));
        let left = rows.iter().find(|b| b.id == "nudge_left").unwrap();
        assert_eq!(left.label, "a");
        assert!(left.help.contains("-0.1 m in x"), "{}", left.help);
        let up = rows.iter().find(|b| b.id == "nudge_up").unwrap();
        assert!(up.help.contains("+0.1 m in y"), "{}", up.help);
    }

    #[test]
    fn mistakes_are_named_with_line_command_and_reason() {
        let text = "[live]\ntake_of = \"T\"\nland = \"q\"\nstop_all = [\"space\", \"s\"]\n\
                    planner = \"Hyper-p\"\nselect = \"s\"\n[lve]\n";
        let e = parse(text, "keys.toml").unwrap_err().to_string();
        assert!(
            e.contains("keys.toml: line 2: live.take_of: unknown command; did you mean `take_off`"),
            "{e}"
        );
        assert!(
            e.contains("line 3: live.land: `q` is bound to both land and quit"),
            "{e}"
        );
        assert!(
            e.contains("line 4: live.stop_all: STOP ALL stays on exactly one key"),
            "{e}"
        );
        assert!(
            e.contains("line 5: live.planner: `Hyper-p`: not a key"),
            "{e}"
        );
        assert!(
            e.contains("line 6: live.select: this command's keys are fixed"),
            "{e}"
        );
        assert!(e.contains("line 7: [lve]: unknown section"), "{e}");
    }

    #[test]
    fn keys_read_as_the_screen_writes_them() {
        for w in [
            "space", "Tab", "S-Tab", "Esc", "Enter", "↑", "F5", "Ctrl-x", "Alt-k", "T", "?",
        ] {
            let s = parse_key(w).unwrap();
            assert_eq!(display(&s[0]), w, "{w}");
        }
        assert_eq!(parse_key("ctrl-X").unwrap().len(), 2);
        assert!(parse_key("Ctrl-c").is_err());
        assert!(parse_key("F13").is_err());
    }

    #[test]
    fn a_syntax_error_names_the_file() {
        let e = parse("[live\n", "mine.toml").unwrap_err().to_string();
        assert!(e.starts_with("mine.toml: not valid TOML"), "{e}");
    }
}
