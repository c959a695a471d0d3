//! What a sweep keeps on disk, and how shards come together.
//!
//! `DIR/sweep.toml` names the sweep: the base mission's fingerprint, the axes and their values,
//! the seeds per point, the CSV header. Every shard started on `DIR` writes the same one (or
//! finds it), so a directory holds one sweep only. Each shard appends its rows to its own
//! `DIR/shard-I-of-N.csv` as runs end, one whole line per write; started again with the same
//! arguments it reads back its complete rows, drops a last line that a kill cut short, and flies
//! only what is missing. `merge` gathers the rows of every shard file of its directories, checks
//! them against the sweep they name (no row missing, none twice, each row's grid values its
//! point's) and writes them in row order as one `sweep.csv`.

use super::grid::cell;
use super::shard::Shard;
use crate::error::user;
use anyhow::{anyhow, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The manifest's file name.
pub const MANIFEST: &str = "sweep.toml";

/// One axis as the manifest keeps it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisRecord {
    /// TOML path.
    pub key: String,
    /// Its values.
    pub values: Vec<toml::Value>,
}

/// `sweep.toml`: what a sweep is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The base mission as it was named (for messages only).
    pub base: String,
    /// FNV-1a of the base mission's text, hex.
    pub base_fingerprint: String,
    /// Runs per grid point with seeds drawn from the point (0: one run with the mission's own).
    pub seeds: u64,
    /// Rows in all: grid points times seed replicas.
    pub rows: usize,
    /// The CSV header.
    pub header: Vec<String>,
    /// Per expectation column: `higher` or `lower`, whichever is worse.
    pub worse: BTreeMap<String, String>,
    /// The axes, in order.
    pub axes: Vec<AxisRecord>,
}

impl Manifest {
    /// Why `other` is not the same sweep, if it is not (the base's path is not compared).
    pub fn differs(&self, other: &Manifest) -> Option<String> {
        if self.base_fingerprint != other.base_fingerprint {
            return Some(format!("the base mission differs ({} vs {})", self.base, other.base));
        }
        let keys = |m: &Manifest| m.axes.iter().map(|a| a.key.clone()).collect::<Vec<_>>().join(" ");
        if keys(self) != keys(other) {
            return Some(format!("the axes differ ({} vs {})", keys(self), keys(other)));
        }
        for (a, b) in self.axes.iter().zip(&other.axes) {
            if a.values != b.values {
                let v = |x: &AxisRecord| x.values.iter().map(cell).collect::<Vec<_>>().join(",");
                return Some(format!("axis {} has other values ({} vs {})", a.key, v(a), v(b)));
            }
        }
        if self.seeds != other.seeds {
            return Some(format!("the seeds per point differ ({} vs {})", self.seeds, other.seeds));
        }
        if self.header != other.header {
            return Some("the columns differ (another version of orchestrator?)".into());
        }
        None
    }

    fn read(dir: &Path) -> Result<Option<Manifest>> {
        let path = dir.join(MANIFEST);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(user(format!("{}: cannot read: {e}", path.display()))),
        };
        toml::from_str(&text).map(Some).map_err(|e| user(format!("{}: not a sweep manifest: {e}", path.display())))
    }
}

/// Makes `dir` this sweep's: a new or empty directory gets the manifest; one holding the same
/// sweep is resumed; anything else is refused.
pub fn claim(dir: &Path, m: &Manifest) -> Result<()> {
    if let Some(old) = Manifest::read(dir)? {
        return match old.differs(m) {
            None => Ok(()),
            Some(why) => Err(user(format!(
                "{} holds another sweep ({why}): choose another --out, or give the arguments it was started with",
                dir.display()
            ))),
        };
    }
    // Shards started at once on one directory all get here: a directory holding only another
    // shard's manifest on its way in is as good as empty.
    let busy = dir.exists()
        && std::fs::read_dir(dir)
            .with_context(|| format!("cannot read {}", dir.display()))?
            .filter_map(|e| e.ok())
            .any(|e| !e.file_name().to_string_lossy().starts_with(".sweep.toml."));
    if busy {
        if let Some(old) = Manifest::read(dir)? {
            return claim_found(dir, &old, m);
        }
        return Err(user(format!(
            "{} is not empty and holds no sweep: choose another --out or remove it",
            dir.display()
        )));
    }
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .with_context(|| format!("cannot restrict {} to its owner", dir.display()))?;
    }
    let tmp = dir.join(format!(".sweep.toml.{}", std::process::id()));
    std::fs::write(&tmp, toml::to_string(m)?).with_context(|| format!("cannot write {}", tmp.display()))?;
    // Whole or not at all; another shard's identical manifest may land first.
    std::fs::rename(&tmp, dir.join(MANIFEST))
        .with_context(|| format!("cannot write {}", dir.join(MANIFEST).display()))?;
    let found = Manifest::read(dir)?.ok_or_else(|| anyhow!("{}: the manifest vanished", dir.display()))?;
    claim_found(dir, &found, m)
}

fn claim_found(dir: &Path, found: &Manifest, m: &Manifest) -> Result<()> {
    match found.differs(m) {
        None => Ok(()),
        Some(why) => Err(user(format!("{} holds another sweep ({why}): choose another --out", dir.display()))),
    }
}

/// A shard's row file, open for appending whole rows.
pub struct RowFile {
    file: std::fs::File,
    path: PathBuf,
}

impl RowFile {
    /// Opens (or creates) `dir/shard-I-of-N.csv`; returns it and the rows it already holds.
    /// A last line without its line break (a kill in the middle of a write) is cut off.
    pub fn open(dir: &Path, shard: Shard, header: &str) -> Result<(RowFile, Vec<usize>)> {
        let path = dir.join(shard.file_name());
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        let mut text = String::new();
        file.read_to_string(&mut text).with_context(|| format!("cannot read {}", path.display()))?;
        let whole = text.rfind('\n').map_or(0, |i| i + 1);
        if whole < text.len() {
            file.set_len(whole as u64).with_context(|| format!("cannot cut the torn row off {}", path.display()))?;
            file.seek(std::io::SeekFrom::End(0))?;
        }
        let mut lines = text[..whole].lines();
        let mut done = Vec::new();
        match lines.next() {
            None => {
                file.write_all(format!("{header}\n").as_bytes())
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Some(h) if h == header => {}
            Some(_) => return Err(user(format!("{}: its header is not this sweep's", path.display()))),
        }
        for (n, line) in lines.enumerate() {
            let row = row_number(line)
                .filter(|&r| shard.holds(r))
                .ok_or_else(|| user(format!("{}: line {} is not a row of this shard", path.display(), n + 2)))?;
            done.push(row);
        }
        Ok((RowFile { file, path }, done))
    }

    /// Appends one row (one write of the whole line).
    pub fn append(&mut self, line: &str) -> Result<()> {
        let mut buf = String::with_capacity(line.len() + 1);
        buf.push_str(line);
        buf.push('\n');
        self.file.write_all(buf.as_bytes()).with_context(|| format!("cannot write {}", self.path.display()))
    }
}

fn row_number(line: &str) -> Option<usize> {
    line.split(',').next()?.parse().ok()
}

/// The cells of one CSV line (quoted cells as `grid::quote` writes them).
pub fn cells(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            c => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// A merged sweep: its manifest and its rows in order.
pub struct Merged {
    /// What sweep it is.
    pub manifest: Manifest,
    /// Row `i` is `rows[i]`, as cells.
    pub rows: Vec<Vec<String>>,
}

/// Gathers the shards in `dirs` into `out/sweep.csv`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Merged> {
    if dirs.is_empty() {
        return Err(user("sweep merge: no directory given"));
    }
    let mut manifest: Option<(Manifest, &PathBuf)> = None;
    let mut rows: BTreeMap<usize, (String, PathBuf)> = BTreeMap::new();
    for dir in dirs {
        let m = Manifest::read(dir)?
            .ok_or_else(|| user(format!("{}: not a sweep directory (no {MANIFEST})", dir.display())))?;
        match &manifest {
            None => manifest = Some((m.clone(), dir)),
            Some((m0, d0)) => {
                if let Some(why) = m0.differs(&m) {
                    return Err(user(format!("{} is not the same sweep as {}: {why}", dir.display(), d0.display())));
                }
            }
        }
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("cannot read {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("shard-") && n.ends_with(".csv"))
            })
            .collect();
        files.sort();
        let header = m.header.join(",");
        for f in files {
            let text = std::fs::read_to_string(&f).map_err(|e| user(format!("{}: cannot read: {e}", f.display())))?;
            // A torn last line is no row: its run is missing until its shard is flown again.
            let whole = text.rfind('\n').map_or(0, |i| i + 1);
            let mut lines = text[..whole].lines();
            if lines.next().is_some_and(|h| h != header) {
                return Err(user(format!("{}: its header is not the sweep's of {}", f.display(), MANIFEST)));
            }
            for (n, line) in lines.enumerate() {
                let row = row_number(line)
                    .filter(|&r| r < m.rows)
                    .ok_or_else(|| user(format!("{}: line {} is not a row of this sweep", f.display(), n + 2)))?;
                if let Some((_, other)) = rows.get(&row) {
                    return Err(user(format!(
                        "run {row} is written twice: in {} and {}",
                        other.display(),
                        f.display()
                    )));
                }
                rows.insert(row, (line.to_string(), f.clone()));
            }
        }
    }
    let (manifest, _) = manifest.ok_or_else(|| anyhow!("no manifest"))?;
    let missing: Vec<usize> = (0..manifest.rows).filter(|r| !rows.contains_key(r)).collect();
    if !missing.is_empty() {
        let some: Vec<String> = missing.iter().take(8).map(|r| r.to_string()).collect();
        return Err(user(format!(
            "{} of {} runs are missing (run {}{}): fly their shards again with the same arguments, they resume",
            missing.len(),
            manifest.rows,
            some.join(", "),
            if missing.len() > 8 { ", ..." } else { "" }
        )));
    }
    let points = super::grid::grid(
        &manifest.axes.iter().map(|a| super::Axis { key: a.key.clone(), values: a.values.clone() }).collect::<Vec<_>>(),
    );
    let per_point = manifest.seeds.max(1) as usize;
    let mut csv = manifest.header.join(",");
    csv.push('\n');
    let mut parsed = Vec::with_capacity(rows.len());
    for (r, (line, file)) in &rows {
        let c = cells(line);
        let want: Vec<String> = points[r / per_point].iter().map(cell).collect();
        if c.len() != manifest.header.len() || c[1..1 + want.len()] != want[..] {
            return Err(user(format!("{}: run {r} is not the grid point its number names", file.display())));
        }
        csv.push_str(line);
        csv.push('\n');
        parsed.push(c);
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let path = out.join("sweep.csv");
    let tmp = out.join(".sweep.csv.tmp");
    std::fs::write(&tmp, csv).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(Merged { manifest, rows: parsed })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::grid::quote;

    #[test]
    fn cells_read_back_what_quote_writes() {
        let line = format!("3,{},x,", quote("a,\"b\""));
        assert_eq!(cells(&line), vec!["3", "a,\"b\"", "x", ""]);
    }

    #[test]
    fn a_torn_row_is_cut_off_and_the_whole_ones_are_kept() {
        let dir = std::env::temp_dir().join(format!("uav-rowfile-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let shard = Shard { index: 1, count: 2 };
        std::fs::write(dir.join(shard.file_name()), "run,x\n1,a\n3,b\n5,c").unwrap();
        let (mut f, done) = RowFile::open(&dir, shard, "run,x").unwrap();
        assert_eq!(done, vec![1, 3], "the torn row 5 is not done");
        f.append("5,c").unwrap();
        assert_eq!(std::fs::read_to_string(dir.join(shard.file_name())).unwrap(), "run,x\n1,a\n3,b\n5,c\n");
        // A row of another shard in this shard's file is refused.
        std::fs::write(dir.join(shard.file_name()), "run,x\n2,a\n").unwrap();
        assert!(RowFile::open(&dir, shard, "run,x").err().unwrap().to_string().contains("line 2"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
