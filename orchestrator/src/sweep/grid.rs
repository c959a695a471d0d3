//! The grid: axes (`--set KEY=VALUES`), the mission file paths they set, their product, and the
//! seeds each grid point derives from its own values.

use anyhow::{anyhow, Result};

/// One `--set KEY=VALUES`.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// TOML path into the mission.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<toml::Value>,
}

impl std::str::FromStr for Axis {
    type Err = String;

    fn from_str(arg: &str) -> Result<Self, String> {
        let (key, list) = arg.split_once('=').ok_or_else(|| format!("--set {arg:?}: expected KEY=VALUES"))?;
        let key = key.trim();
        if key.is_empty() {
            return Err(format!("--set {arg:?}: the key is empty"));
        }
        parse_path(key).map_err(|e| format!("--set {arg:?}: {e}"))?;
        let values = parse_values(list.trim()).map_err(|e| format!("--set {arg:?}: {e}"))?;
        Ok(Axis { key: key.to_string(), values })
    }
}

/// Values: `FROM:TO:STEP` (numbers, both ends included) or a comma-separated list; each item is
/// read as TOML (a number, a boolean, a quoted string) or else taken as a bare string.
fn parse_values(list: &str) -> Result<Vec<toml::Value>, String> {
    if list.is_empty() {
        return Err("no values".into());
    }
    let parts: Vec<&str> = list.split(':').collect();
    if parts.len() == 3 {
        let num = |s: &str| s.trim().parse::<f64>().map_err(|_| format!("{s:?} in the range is not a number"));
        let (from, to, step) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
        if !(from.is_finite() && to.is_finite() && step.is_finite() && step > 0.0 && to >= from) {
            return Err(format!("range {list}: needs FROM <= TO and STEP > 0"));
        }
        let count = ((to - from) / step + 1e-9).floor() as usize + 1;
        if count > 100_000 {
            return Err(format!("range {list} has {count} values; at most 100000"));
        }
        let ints = [from, to, step].iter().all(|x| x.fract() == 0.0);
        return Ok((0..count)
            .map(|i| {
                let x = from + i as f64 * step;
                if ints {
                    toml::Value::Integer(x as i64)
                } else {
                    // Rounded to the step's precision: 0.1 + 2 * 0.1 prints as 0.3.
                    toml::Value::Float((x * 1e12).round() / 1e12)
                }
            })
            .collect());
    }
    if parts.len() != 1 {
        return Err(format!("{list:?}: a range is FROM:TO:STEP"));
    }
    list.split(',')
        .map(|item| {
            let item = item.trim();
            if item.is_empty() {
                return Err("an empty value in the list".to_string());
            }
            let parsed: Result<toml::Table, _> = toml::from_str(&format!("v = {item}"));
            Ok(parsed.ok().and_then(|mut t| t.remove("v")).unwrap_or_else(|| toml::Value::String(item.to_string())))
        })
        .collect()
}

/// One step of a path: a table key, optionally indexed (`faults[0]`).
#[derive(Debug, PartialEq)]
struct Step {
    key: String,
    index: Option<usize>,
}

fn parse_path(path: &str) -> Result<Vec<Step>, String> {
    path.split('.')
        .map(|part| {
            let (key, index) = match part.split_once('[') {
                Some((k, rest)) => {
                    let i = rest
                        .strip_suffix(']')
                        .and_then(|n| n.parse::<usize>().ok())
                        .ok_or_else(|| format!("{part:?}: an index is [N]"))?;
                    (k, Some(i))
                }
                None => (part, None),
            };
            if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(format!("{part:?} is not a key of the mission file"));
            }
            Ok(Step { key: key.to_string(), index })
        })
        .collect()
}

/// Sets `path` in `doc` to `value`: missing tables are created, arrays must hold the index.
pub(crate) fn set(doc: &mut toml::Table, path: &str, value: toml::Value) -> Result<()> {
    let steps = parse_path(path).map_err(|e| anyhow!(e))?;
    let mut table = doc;
    for (n, step) in steps.iter().enumerate() {
        let last = n + 1 == steps.len();
        match step.index {
            None if last => {
                table.insert(step.key.clone(), value);
                return Ok(());
            }
            None => {
                let entry = table.entry(step.key.clone()).or_insert_with(|| toml::Value::Table(Default::default()));
                table = entry.as_table_mut().ok_or_else(|| anyhow!("{path}: `{}` is not a table", step.key))?;
            }
            Some(i) => {
                let array = table
                    .get_mut(&step.key)
                    .and_then(|v| v.as_array_mut())
                    .ok_or_else(|| anyhow!("{path}: the mission has no list `{}`", step.key))?;
                let len = array.len();
                let item = array.get_mut(i).ok_or_else(|| anyhow!("{path}: `{}` has {len} entries", step.key))?;
                if last {
                    *item = value;
                    return Ok(());
                }
                table = item.as_table_mut().ok_or_else(|| anyhow!("{path}: `{}[{i}]` is not a table", step.key))?;
            }
        }
    }
    Ok(())
}

/// The grid points, in order (the last axis varies fastest).
pub(crate) fn grid(axes: &[Axis]) -> Vec<Vec<toml::Value>> {
    let mut points = vec![Vec::new()];
    for a in axes {
        points = points
            .into_iter()
            .flat_map(|p| {
                a.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(v.clone());
                    q
                })
            })
            .collect();
    }
    points
}

/// A grid point in words: `faults[0].at=45, faults[0].uav=2`.
pub(crate) fn label(axes: &[Axis], point: &[toml::Value]) -> String {
    axes.iter().zip(point).map(|(a, v)| format!("{}={}", a.key, cell(v))).collect::<Vec<_>>().join(", ")
}

/// A value as a CSV cell reads it (a string without its quotes).
pub(crate) fn cell(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// A CSV cell, quoted when it holds a comma, a quote or a line break.
pub(crate) fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// FNV-1a, 64 bits: a fingerprint that is the same on every machine and every build.
pub(crate) fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3))
}

/// The seed of replica `replica` of the grid point `label` names: drawn from the point's own
/// values, so the point flies the same in any shard, on any machine, in any grid holding it.
/// 63 bits, as a TOML integer holds.
pub(crate) fn point_seed(label: &str, replica: u64) -> u64 {
    let mut rng = uav_contract::rng::SplitMix64(fnv1a(label.as_bytes()) ^ replica.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    rng.next_u64() >> 1
}

/// The seed of a mission's random kills, drawn from its point seed (the noise takes the point
/// seed itself).
pub(crate) fn kill_seed(seed: u64) -> u64 {
    uav_contract::rng::SplitMix64(seed).next_u64() >> 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_lists_or_inclusive_ranges() {
        let a: Axis = "gains.rho=0.1,0.2".parse().expect("list");
        assert_eq!(a.values, vec![toml::Value::Float(0.1), toml::Value::Float(0.2)]);
        let a: Axis = "faults[0].uav=1:6:1".parse().expect("range");
        assert_eq!(a.values, (1..=6).map(toml::Value::Integer).collect::<Vec<_>>());
        let a: Axis = "faults[0].at=45:55:2.5".parse().expect("range");
        assert_eq!(a.values.len(), 5);
        assert_eq!(a.values[4], toml::Value::Float(55.0));
        let a: Axis = "gains.protocol=robust,adaptive".parse().expect("words");
        assert_eq!(a.values[0], toml::Value::String("robust".into()));
        assert!("gains.rho".parse::<Axis>().unwrap_err().contains("KEY=VALUES"));
        assert!("x=1:0:1".parse::<Axis>().unwrap_err().contains("FROM <= TO"));
        assert!("faults[a].at=1".parse::<Axis>().unwrap_err().contains("[N]"));
        assert!("a..b=1".parse::<Axis>().unwrap_err().contains("not a key"));
    }

    #[test]
    fn a_path_sets_nested_values_and_names_what_is_missing() {
        let mut doc: toml::Table =
            toml::from_str("dt = 0.001\n[[faults]]\nkind = \"kill\"\nuav = 6\nat = 50.0\n").unwrap();
        set(&mut doc, "hardware.noise_seed", toml::Value::Integer(3)).unwrap();
        set(&mut doc, "faults[0].at", toml::Value::Float(45.0)).unwrap();
        assert_eq!(doc["hardware"]["noise_seed"].as_integer(), Some(3));
        assert_eq!(doc["faults"][0]["at"].as_float(), Some(45.0));
        let e = set(&mut doc, "faults[2].at", toml::Value::Float(1.0)).unwrap_err().to_string();
        assert!(e.contains("has 1 entries"), "{e}");
        let e = set(&mut doc, "links[0].from", toml::Value::Float(1.0)).unwrap_err().to_string();
        assert!(e.contains("no list `links`"), "{e}");
        let e = set(&mut doc, "dt.x", toml::Value::Float(1.0)).unwrap_err().to_string();
        assert!(e.contains("not a table"), "{e}");
    }

    #[test]
    fn the_grid_is_the_product_of_the_axes_last_fastest() {
        let axes: Vec<Axis> = vec!["a=1,2".parse().unwrap(), "b=x,y,z".parse().unwrap()];
        let g = grid(&axes);
        assert_eq!(g.len(), 6);
        assert_eq!(cell(&g[0][0]), "1");
        assert_eq!(cell(&g[1][1]), "y");
        assert_eq!(cell(&g[3][0]), "2");
    }

    #[test]
    fn a_points_seeds_come_from_its_values_alone() {
        let a: Vec<Axis> = vec!["x=1,2,3".parse().unwrap()];
        let b: Vec<Axis> = vec!["x=3,4".parse().unwrap()];
        // x=3 is point 2 of one grid and point 0 of the other: the same seeds.
        let (la, lb) = (label(&a, &grid(&a)[2]), label(&b, &grid(&b)[0]));
        assert_eq!(la, lb);
        assert_eq!(point_seed(&la, 0), point_seed(&lb, 0));
        assert_ne!(point_seed(&la, 0), point_seed(&la, 1), "replicas differ");
        assert_ne!(point_seed(&la, 0), point_seed(&label(&a, &grid(&a)[1]), 0), "points differ");
        assert!(point_seed(&la, 7) <= i64::MAX as u64 && kill_seed(point_seed(&la, 7)) <= i64::MAX as u64);
    }
}
