//! CSV export (`cfswarm review FILE --csv DIR`): one file per topic, named after the topic
//! (`/cf1/state` → `cf1_state.csv`), one row per message in log-time order.
//!
//! Columns: `log_time_ns`, `t_s` (seconds since the run's start), then the message's JSON
//! flattened: nested objects become dotted names (`position_m.x`), arrays of objects get an
//! index (`pairs[0].distance_m`), arrays of plain values fit in one cell, space-separated
//! (`admm_primal_residual`). Columns are the union over the topic's messages, in order of first
//! appearance; a message without a column leaves its cell empty, as does JSON `null`.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::config::RecordError;
use super::log::FlightLog;
use super::run::file_safe;

fn scalar(v: &Value) -> Option<String> {
    match v {
        Value::Null => Some(String::new()),
        Value::Bool(b) => Some(b.to_string()),
        Value::Number(n) => Some(n.to_string()),
        Value::String(s) => Some(s.clone()),
        Value::Array(_) | Value::Object(_) => None,
    }
}

/// Flatten `v` under `prefix` into `(column, cell)` pairs.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    let join = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        Value::Object(map) => {
            for (k, x) in map {
                flatten(&join(k), x, out);
            }
        }
        Value::Array(items) => {
            let cells: Option<Vec<String>> = items.iter().map(scalar).collect();
            match cells {
                Some(cells) => out.push((prefix.to_string(), cells.join(" "))),
                None => {
                    for (i, x) in items.iter().enumerate() {
                        flatten(&format!("{prefix}[{i}]"), x, out);
                    }
                }
            }
        }
        _ => out.push((prefix.to_string(), scalar(v).unwrap_or_default())),
    }
}

fn quote(cell: &str) -> String {
    if cell.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", cell.replace('"', "\"\""))
    } else {
        cell.to_string()
    }
}

/// The CSV file name of a topic.
pub fn csv_name(topic: &str) -> String {
    let stem = topic.trim_matches('/').replace('/', "_");
    format!("{}.csv", file_safe(&stem))
}

/// Write one CSV per topic of `log` into `dir` (created if needed); returns the files.
pub fn export_csv(log: &FlightLog, dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    let io_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RecordError::Csv { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let start = log.start_ns().unwrap_or(0);
    let mut written = Vec::new();
    let topics: Vec<String> = log.topics().map(|(t, _)| t.to_string()).collect();
    for topic in topics {
        let rows: Vec<(u64, Vec<(String, String)>)> = log
            .topic(&topic)
            .map(|m| {
                let mut cells = Vec::new();
                flatten("", &m.record.to_value(), &mut cells);
                (m.log_time_ns, cells)
            })
            .collect();
        let mut columns: Vec<String> = Vec::new();
        let mut index: HashMap<String, usize> = HashMap::new();
        for (_, cells) in &rows {
            for (c, _) in cells {
                if !index.contains_key(c) {
                    index.insert(c.clone(), columns.len());
                    columns.push(c.clone());
                }
            }
        }
        let path = dir.join(csv_name(&topic));
        let file = std::fs::File::create(&path).map_err(io_err(&path))?;
        let mut out = std::io::BufWriter::new(file);
        let mut text = String::from("log_time_ns,t_s");
        for c in &columns {
            text.push(',');
            text.push_str(&quote(c));
        }
        text.push('\n');
        for (t, cells) in &rows {
            let mut line = vec![String::new(); columns.len()];
            for (c, v) in cells {
                line[index[c]] = quote(v);
            }
            let t_s = t.saturating_sub(start) as f64 * 1e-9;
            text.push_str(&format!("{t},{t_s:.9},{}\n", line.join(",")));
            if text.len() > 1 << 16 {
                out.write_all(text.as_bytes()).map_err(io_err(&path))?;
                text.clear();
            }
        }
        out.write_all(text.as_bytes()).map_err(io_err(&path))?;
        out.flush().map_err(io_err(&path))?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flattening_names_nested_fields_and_keeps_plain_arrays_in_one_cell() {
        let v = serde_json::json!({
            "p": {"x": 1.5, "y": null},
            "r": [1, 2.5],
            "pairs": [{"a": "cf1", "d": 0.3}],
            "s": "a,\"b\""
        });
        let mut out = Vec::new();
        flatten("", &v, &mut out);
        let get = |k: &str| out.iter().find(|(c, _)| c == k).map(|(_, v)| v.as_str());
        assert_eq!(get("p.x"), Some("1.5"));
        assert_eq!(get("p.y"), Some(""));
        assert_eq!(get("r"), Some("1 2.5"));
        assert_eq!(get("pairs[0].a"), Some("cf1"));
        assert_eq!(quote(get("s").unwrap()), "\"a,\"\"b\"\"\"");
        assert_eq!(csv_name("/cf1/state"), "cf1_state.csv");
    }
}
