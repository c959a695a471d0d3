//! `--shard I/N`: which rows of a sweep one process flies.
//!
//! The split is fixed: the rows of a sweep are numbered in grid order (the last axis fastest,
//! then the seed replica), and shard I of N (0-based) flies the rows whose number is I modulo N.
//! The same grid and N always give the same split, every row lands in exactly one shard, and
//! neighbouring rows (which cost about the same) spread over all shards.
//!
//! `--shard auto` takes I and N from Slurm's job array (`SLURM_ARRAY_TASK_ID` less
//! `SLURM_ARRAY_TASK_MIN`, and `SLURM_ARRAY_TASK_COUNT`; the array must be a plain range such
//! as `--array=0-15` or `1-16`, with any `%` limit). `--shard auto/N` takes I from the
//! environment and N from the argument: Kubernetes' Indexed Jobs set `JOB_COMPLETION_INDEX`
//! alone, so N there is the job's `completions`.

/// A `--shard` argument before the environment is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardSpec {
    /// `I/N`.
    Fixed(Shard),
    /// `auto` or `auto/N`.
    Auto(Option<usize>),
}

/// Shard `index` of `count` (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// I.
    pub index: usize,
    /// N.
    pub count: usize,
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Whether row `row` is this shard's.
    pub fn holds(&self, row: usize) -> bool {
        row % self.count == self.index
    }

    /// The file of its rows, `shard-I-of-N.csv`.
    pub fn file_name(&self) -> String {
        format!("shard-{}-of-{}.csv", self.index, self.count)
    }
}

fn count(n: &str, what: &str) -> Result<usize, String> {
    match n.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("{what} {n:?} is not a count of at least 1")),
    }
}

impl std::str::FromStr for ShardSpec {
    type Err = String;

    fn from_str(arg: &str) -> Result<Self, String> {
        let bad = || format!("--shard {arg:?}: expected I/N (0 <= I < N), auto or auto/N");
        match arg.split_once('/') {
            None if arg == "auto" => Ok(ShardSpec::Auto(None)),
            None => Err(bad()),
            Some(("auto", n)) => Ok(ShardSpec::Auto(Some(count(n, "N").map_err(|e| format!("--shard {arg:?}: {e}"))?))),
            Some((i, n)) => {
                let index = i.trim().parse::<usize>().map_err(|_| bad())?;
                let count = count(n, "N").map_err(|e| format!("--shard {arg:?}: {e}"))?;
                if index >= count {
                    return Err(format!("--shard {arg:?}: I must be below N (shards are numbered from 0)"));
                }
                Ok(ShardSpec::Fixed(Shard { index, count }))
            }
        }
    }
}

impl ShardSpec {
    /// The shard, reading the engine's environment through `env` when asked to.
    pub fn resolve(self, env: impl Fn(&str) -> Option<String>) -> Result<Shard, String> {
        let n = match self {
            ShardSpec::Fixed(s) => return Ok(s),
            ShardSpec::Auto(n) => n,
        };
        let num = |name: &str| -> Result<Option<usize>, String> {
            env(name)
                .map(|v| v.trim().parse::<usize>().map_err(|_| format!("--shard auto: {name}={v:?} is not a number")))
                .transpose()
        };
        let (index, count) = if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let total = num("SLURM_ARRAY_TASK_COUNT")?
                .ok_or("--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not")?;
            if let Some(max) = num("SLURM_ARRAY_TASK_MAX")? {
                if max + 1 - min.min(max + 1) != total {
                    return Err(format!(
                        "--shard auto: the job array {min}-{max} has {total} tasks, not one per index: \
                         give it a plain range (--array=0-{})",
                        total.max(1) - 1
                    ));
                }
            }
            let index = id.checked_sub(min).ok_or("--shard auto: SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?;
            if let Some(n) = n.filter(|&n| n != total) {
                return Err(format!("--shard auto/{n}: the Slurm job array has {total} tasks"));
            }
            (index, total)
        } else if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let count = n.ok_or(
                "--shard auto: JOB_COMPLETION_INDEX gives the index alone: give the count as --shard auto/N \
                 (N: the job's completions)",
            )?;
            (index, count)
        } else {
            return Err(
                "--shard auto: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set (not a Slurm array task \
                 or a Kubernetes Indexed Job): give --shard I/N"
                    .into(),
            );
        };
        if index >= count {
            return Err(format!("--shard auto: index {index} of the environment is not below its count {count}"));
        }
        Ok(Shard { index, count })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn every_row_is_in_exactly_one_shard() {
        for n in 1..7 {
            for row in 0..50 {
                let holders = (0..n).filter(|&i| Shard { index: i, count: n }.holds(row)).count();
                assert_eq!(holders, 1, "row {row} of {n} shards");
            }
        }
    }

    #[test]
    fn a_shard_is_given_or_read_from_slurm_or_kubernetes() {
        let fixed: ShardSpec = "2/5".parse().unwrap();
        assert_eq!(fixed.resolve(env(&[])), Ok(Shard { index: 2, count: 5 }));
        assert!("5/5".parse::<ShardSpec>().unwrap_err().contains("below N"));
        assert!("1/0".parse::<ShardSpec>().unwrap_err().contains("at least 1"));
        assert!("x".parse::<ShardSpec>().unwrap_err().contains("I/N"));
        let auto: ShardSpec = "auto".parse().unwrap();
        // Slurm numbers an array as it was submitted: --array=1-4 is shards 0..4.
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert_eq!(auto.resolve(env(&slurm)), Ok(Shard { index: 2, count: 4 }));
        let e = "auto/5".parse::<ShardSpec>().unwrap().resolve(env(&slurm)).unwrap_err();
        assert!(e.contains("has 4 tasks"), "{e}");
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "6"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert!(auto.resolve(env(&stepped)).unwrap_err().contains("plain range"));
        let k8s = [("JOB_COMPLETION_INDEX", "7")];
        assert_eq!("auto/8".parse::<ShardSpec>().unwrap().resolve(env(&k8s)), Ok(Shard { index: 7, count: 8 }));
        assert!(auto.resolve(env(&k8s)).unwrap_err().contains("auto/N"));
        assert!("auto/7".parse::<ShardSpec>().unwrap().resolve(env(&k8s)).unwrap_err().contains("not below"));
        assert!(auto.resolve(env(&[])).unwrap_err().contains("give --shard I/N"));
    }
}
