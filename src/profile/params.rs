//! `[firmware_params]`: firmware parameters set on every drone at connect, and per drone
//! (`[[drone]] firmware_params`), as Crazyswarm2's `firmware_params` does. Written as groups
//! (`[firmware_params.stabilizer] estimator = 2`) or as full names
//! (`"stabilizer.estimator" = 2`); values are numbers or booleans (true = 1). A drone's own
//! value wins over the shared one. Whether a name exists, is writable and takes the value is
//! known only from the drone's TOC: the bring-up ([`crate::mission::bringup`]) checks that,
//! writes each one and reads it back.

use crate::config::ConfigProblem;

/// One parameter to set: the firmware's full name (`group.name`) and the value (in the
/// parameter's own units; the firmware stores it in its TOC type).
#[derive(Clone, Debug, PartialEq)]
pub struct FirmwareParam {
    pub name: String,
    pub value: f64,
}

/// The parameters of a `firmware_params` table, in name order (the order they are written to
/// the drone); problems under `key`.
pub(crate) fn parse(
    table: &toml::Table,
    key: &str,
    problems: &mut Vec<ConfigProblem>,
) -> Vec<FirmwareParam> {
    let mut out = Vec::new();
    for (k, v) in table {
        match v {
            toml::Value::Table(group) => {
                for (name, v) in group {
                    push(
                        &format!("{k}.{name}"),
                        v,
                        &format!("{key}.{k}.{name}"),
                        &mut out,
                        problems,
                    );
                }
            }
            _ => push(k, v, &format!("{key}.{k}"), &mut out, problems),
        }
    }
    out
}

fn push(
    full: &str,
    v: &toml::Value,
    key: &str,
    out: &mut Vec<FirmwareParam>,
    problems: &mut Vec<ConfigProblem>,
) {
    let parts: Vec<&str> = full.split('.').collect();
    let well_formed = parts.len() == 2
        && parts
            .iter()
            .all(|p| !p.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
    if !well_formed {
        problems.push(ConfigProblem::new(
            key,
            format!(
                "`{full}` is not a parameter name; expected group.name (e.g. stabilizer.estimator)"
            ),
        ));
        return;
    }
    let value = match v {
        toml::Value::Integer(i) => *i as f64,
        toml::Value::Float(f) if f.is_finite() => *f,
        toml::Value::Boolean(b) => f64::from(u8::from(*b)),
        other => {
            problems.push(ConfigProblem::new(
                key,
                format!("expected a number or true/false, got {}", other.type_str()),
            ));
            return;
        }
    };
    out.push(FirmwareParam {
        name: full.to_string(),
        value,
    });
}

/// The shared parameters with a drone's own on top (a name set in both takes the drone's).
pub(crate) fn merge(shared: &[FirmwareParam], own: &[FirmwareParam]) -> Vec<FirmwareParam> {
    let mut out: Vec<FirmwareParam> = shared
        .iter()
        .filter(|p| !own.iter().any(|o| o.name == p.name))
        .cloned()
        .collect();
    out.extend(own.iter().cloned());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_and_full_names_read_alike_and_the_drone_wins() {
        let t: toml::Table =
            "\"stabilizer.estimator\" = 2\n[kalman]\npNAcc_xy = 0.5\n[led]\non = true\n"
                .parse()
                .unwrap();
        let mut p = Vec::new();
        let shared = parse(&t, "firmware_params", &mut p);
        assert!(p.is_empty(), "{p:?}");
        let names: Vec<_> = shared.iter().map(|x| (x.name.as_str(), x.value)).collect();
        assert_eq!(
            names,
            vec![
                ("kalman.pNAcc_xy", 0.5),
                ("led.on", 1.0),
                ("stabilizer.estimator", 2.0)
            ]
        );
        let own = vec![FirmwareParam {
            name: "kalman.pNAcc_xy".into(),
            value: 1.0,
        }];
        let m = merge(&shared, &own);
        assert_eq!(m.len(), 3);
        assert_eq!(
            m.iter()
                .find(|x| x.name == "kalman.pNAcc_xy")
                .unwrap()
                .value,
            1.0
        );
    }

    #[test]
    fn bad_names_and_values_are_named() {
        let t: toml::Table = "\"estimator\" = 2\n\"a.b.c\" = 1\n[kalman]\nx = \"high\"\n"
            .parse()
            .unwrap();
        let mut p = Vec::new();
        let _ = parse(&t, "firmware_params", &mut p);
        let keys: Vec<_> = p.iter().map(|x| x.key.clone()).collect();
        assert_eq!(
            keys,
            vec![
                "firmware_params.a.b.c",
                "firmware_params.estimator",
                "firmware_params.kalman.x"
            ]
        );
    }
}
