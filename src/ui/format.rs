//! Text formatting of numbers for the console: fixed widths, units in the text, `-` for
//! values not known yet. Inputs are SI (s, m, V) or as their names say (`_ms`, `_pps`).

/// `mm:ss.s` for a time in seconds (negative and non-finite times show as `--:--.-`).
pub fn clock(t_s: f64) -> String {
    if !t_s.is_finite() || t_s < 0.0 {
        return "--:--.-".into();
    }
    let tenths = (t_s * 10.0).floor() as u64;
    let minutes = tenths / 600;
    let rest = tenths % 600;
    format!("{minutes:02}:{:02}.{}", rest / 10, rest % 10)
}

/// A value with `decimals` and a unit suffix, or `-` when unknown.
pub fn opt(value: Option<f64>, decimals: usize, unit: &str) -> String {
    match value {
        Some(v) if v.is_finite() => format!("{v:.decimals$}{unit}"),
        _ => "-".into(),
    }
}

/// Packets per second, compact (`950`, `1.2k`).
pub fn pps(v: f64) -> String {
    if !v.is_finite() || v < 0.0 {
        "-".into()
    } else if v >= 9_999.5 {
        format!("{:.0}k", v / 1000.0)
    } else if v >= 999.5 {
        format!("{:.1}k", v / 1000.0)
    } else {
        format!("{v:.0}")
    }
}

/// A count with thousands separators (`12 345`).
pub fn count(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(ch);
    }
    out
}

/// A residual in short scientific notation (`1.2e-3`).
pub fn sci(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.1e}"),
        _ => "-".into(),
    }
}

/// `1`, `-0.5`, `0.25`: a number with at most two decimals and no trailing zeros.
pub fn trim_num(v: f64) -> String {
    let v = if v.abs() < 5e-3 { 0.0 } else { v };
    let s = format!("{v:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The file name part of a path (recordings are shown by name; the full path is in the log).
pub fn file_name(path: &str) -> &str {
    path.rsplit(['/', '\\']).next().unwrap_or(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_reads_minutes_seconds_tenths() {
        assert_eq!(clock(0.0), "00:00.0");
        assert_eq!(clock(62.37), "01:02.3");
        assert_eq!(clock(-1.0), "--:--.-");
        assert_eq!(clock(f64::NAN), "--:--.-");
    }

    #[test]
    fn numbers_carry_units_or_a_dash() {
        assert_eq!(opt(Some(3.914), 2, "V"), "3.91V");
        assert_eq!(opt(None, 2, "V"), "-");
        assert_eq!(opt(Some(f64::INFINITY), 1, "ms"), "-");
        assert_eq!(pps(950.2), "950");
        assert_eq!(pps(1234.0), "1.2k");
        assert_eq!(pps(25_000.0), "25k");
        assert_eq!(count(1_234_567), "1 234 567");
        assert_eq!(count(12), "12");
    }

    #[test]
    fn numbers_lose_trailing_zeros() {
        assert_eq!(trim_num(1.0), "1");
        assert_eq!(trim_num(-0.5), "-0.5");
        assert_eq!(trim_num(0.25), "0.25");
        assert_eq!(trim_num(-1e-12), "0");
    }

    #[test]
    fn file_names_drop_the_directory() {
        assert_eq!(file_name("logs/2024/flight.mcap"), "flight.mcap");
        assert_eq!(file_name("flight.mcap"), "flight.mcap");
    }
}
