//! Writing a command's result files as one set: whole, all of them or none, and only inside the
//! output folder.
//!
//! An [`OutputSet`] collects the files in memory; [`OutputSet::commit`] writes each to a new
//! temporary sibling, and only when every one is written renames them into place (moving any
//! earlier file aside first and restoring it if a later rename fails). A failure at any point
//! removes the temporaries and leaves the earlier set as it was. Names are checked as they are
//! added: relative, without `..`, a NUL or an empty part, and not twice in one set.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Component, Path, PathBuf};

use super::table::Table;
use super::StudyError;
use crate::plot::{render, Figure};

/// A user-given name that becomes part of a file name (a study's `name`, a figure's `name`):
/// it must be one plain file-name part. `key` names it in the error.
pub fn check_name(key: &str, name: &str) -> Result<(), StudyError> {
    let why = if name.is_empty() {
        Some("a non-empty file name")
    } else if name.contains('\0') {
        Some("a file name without NUL")
    } else if name.contains('/') || name.contains('\\') {
        Some("a file name without a path separator (files go inside --out)")
    } else if name == "." || name == ".." || name.starts_with('.') {
        Some("a file name that does not start with `.` (files go inside --out)")
    } else if name.len() > 200 {
        Some("a file name of at most 200 bytes")
    } else {
        None
    };
    match why {
        Some(allowed) => Err(StudyError::Invalid {
            key: key.to_owned(),
            value: format!("{name:?}"),
            allowed: allowed.to_owned(),
        }),
        None => Ok(()),
    }
}

/// A CSV result never holds NaN or an infinity: a value that overflowed is an error naming
/// the file, the column and the row, not a number a reader would take for data.
fn check_finite(rel: &Path, bytes: &[u8]) -> Result<(), StudyError> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(bytes);
    let mut header: Vec<String> = Vec::new();
    for (row, record) in r.records().enumerate() {
        let Ok(record) = record else { continue };
        if row == 0 {
            header = record.iter().map(str::to_owned).collect();
            continue;
        }
        if let Some((col, _)) = record
            .iter()
            .enumerate()
            .find(|(_, f)| matches!(f.trim(), "NaN" | "inf" | "-inf" | "+inf"))
        {
            return Err(StudyError::NonFinite {
                path: rel.to_owned(),
                column: header.get(col).cloned().unwrap_or_else(|| col.to_string()),
                row,
            });
        }
    }
    Ok(())
}

/// An output folder given by the user (`key` names it): a directory, or a path where one can
/// be made, each part a legal file name. Checked before any work, so that a run is not lost
/// at the end on a path that could never hold it.
pub fn check_out(key: &str, out: &Path) -> Result<(), StudyError> {
    let refuse = |allowed: &str| {
        Err(StudyError::invalid(
            key,
            format!("{:?}", out.display().to_string()),
            allowed,
        ))
    };
    if out.as_os_str().is_empty() {
        return refuse("a folder path (empty)");
    }
    if out.exists() && !out.is_dir() {
        return refuse(
            "a folder: this path is a file (the command writes several files into --out)",
        );
    }
    if out.components().any(|c| c.as_os_str().len() > 255) {
        return refuse("a path whose every part is at most 255 bytes (the file system's limit)");
    }
    let mut up = out.parent();
    while let Some(p) = up {
        if p.exists() {
            if !p.is_dir() {
                return refuse("a path below folders, not below a file");
            }
            break;
        }
        up = p.parent();
    }
    Ok(())
}

/// The file system operations a commit needs; the real one, or a test double that fails on
/// purpose (a full disk) to check that nothing is half-written.
pub trait FileSystem {
    /// Creates a directory and its parents.
    fn create_dir_all(&mut self, dir: &Path) -> std::io::Result<()>;
    /// Writes bytes to a new file (fails if it exists: a temporary is never an existing link).
    fn write_new(&mut self, path: &Path, bytes: &[u8]) -> std::io::Result<()>;
    /// Renames a file.
    fn rename(&mut self, from: &Path, to: &Path) -> std::io::Result<()>;
    /// Removes a file.
    fn remove(&mut self, path: &Path) -> std::io::Result<()>;
}

/// The machine's file system.
pub struct RealFileSystem;

impl FileSystem for RealFileSystem {
    fn create_dir_all(&mut self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)
    }
    fn write_new(&mut self, path: &Path, bytes: &[u8]) -> std::io::Result<()> {
        let mut f = OpenOptions::new().write(true).create_new(true).open(path)?;
        f.write_all(bytes)?;
        f.sync_all()
    }
    fn rename(&mut self, from: &Path, to: &Path) -> std::io::Result<()> {
        std::fs::rename(from, to)
    }
    fn remove(&mut self, path: &Path) -> std::io::Result<()> {
        std::fs::remove_file(path)
    }
}

/// The files one command writes, under one output folder.
#[derive(Debug)]
pub struct OutputSet {
    root: PathBuf,
    files: Vec<(PathBuf, Vec<u8>)>,
}

impl OutputSet {
    /// An empty set of files under `root` (the command's `--out`).
    pub fn new(root: &Path) -> Self {
        Self {
            root: root.to_owned(),
            files: Vec::new(),
        }
    }

    /// The output folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Adds a file at `rel` (relative to the output folder).
    pub fn add(&mut self, rel: impl AsRef<Path>, bytes: Vec<u8>) -> Result<(), StudyError> {
        let rel = rel.as_ref();
        let inside = !rel.as_os_str().is_empty()
            && rel.components().all(|c| matches!(c, Component::Normal(_)))
            && !rel.to_string_lossy().contains('\0');
        if !inside {
            return Err(StudyError::OutsideOutput {
                path: rel.to_owned(),
            });
        }
        let path = self.root.join(rel);
        if self.files.iter().any(|(p, _)| *p == path) {
            return Err(StudyError::DuplicateOutput { path });
        }
        self.files.push((path, bytes));
        Ok(())
    }

    /// Adds rows of serialisable records as CSV.
    pub fn csv<T: serde::Serialize>(
        &mut self,
        rel: impl AsRef<Path>,
        rows: &[T],
    ) -> Result<(), StudyError> {
        let rel = rel.as_ref();
        let encode = |source| StudyError::Encode {
            path: rel.to_owned(),
            source: Box::new(source),
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        for r in rows {
            w.serialize(r).map_err(|e| encode(EncodeError::Csv(e)))?;
        }
        let bytes = w
            .into_inner()
            .map_err(|e| encode(EncodeError::Io(e.into_error())))?;
        check_finite(rel, &bytes)?;
        self.add(rel, bytes)
    }

    /// Adds a table as CSV.
    pub fn table(&mut self, rel: impl AsRef<Path>, table: &Table) -> Result<(), StudyError> {
        let rel = rel.as_ref();
        let encode = |source| StudyError::Encode {
            path: rel.to_owned(),
            source: Box::new(source),
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        for r in std::iter::once(&table.header).chain(&table.rows) {
            w.write_record(r).map_err(|e| encode(EncodeError::Csv(e)))?;
        }
        let bytes = w
            .into_inner()
            .map_err(|e| encode(EncodeError::Io(e.into_error())))?;
        check_finite(rel, &bytes)?;
        self.add(rel, bytes)
    }

    /// Adds a value as pretty JSON.
    pub fn json<T: serde::Serialize>(
        &mut self,
        rel: impl AsRef<Path>,
        value: &T,
    ) -> Result<(), StudyError> {
        let rel = rel.as_ref();
        let text = serde_json::to_string_pretty(value).map_err(|e| StudyError::Encode {
            path: rel.to_owned(),
            source: Box::new(EncodeError::Json(e)),
        })?;
        self.add(rel, text.into_bytes())
    }

    /// Adds an array as a `.npy` file (numpy's format, C order, little-endian): gridded
    /// results for numpy and MATLAB. NaN marks a cell without a value, as numpy does.
    pub fn npy<A, D>(
        &mut self,
        rel: impl AsRef<Path>,
        array: &ndarray::Array<A, D>,
    ) -> Result<(), StudyError>
    where
        A: ndarray_npy::WritableElement,
        D: ndarray::Dimension,
    {
        use ndarray_npy::WriteNpyExt;
        let rel = rel.as_ref();
        let mut bytes = Vec::new();
        array
            .write_npy(&mut bytes)
            .map_err(|e| StudyError::Encode {
                path: rel.to_owned(),
                source: Box::new(EncodeError::Npy(e)),
            })?;
        self.add(rel, bytes)
    }

    /// Adds a figure as `<stem>.png` and `<stem>.svg`.
    pub fn figure(&mut self, stem: &str, figure: &Figure) -> Result<(), StudyError> {
        let drawn = render(figure, Path::new(stem))?;
        self.add(format!("{stem}.png"), drawn.png)?;
        self.add(format!("{stem}.svg"), drawn.svg.into_bytes())
    }

    /// Writes the whole set (see the module documentation) and returns the paths written.
    pub fn commit(self) -> Result<Vec<PathBuf>, StudyError> {
        self.commit_to(&mut RealFileSystem)
    }

    /// [`OutputSet::commit`] through a given file system.
    pub fn commit_to(self, fs: &mut dyn FileSystem) -> Result<Vec<PathBuf>, StudyError> {
        let io = |path: &Path| {
            let path = path.to_owned();
            move |source| StudyError::Io { path, source }
        };
        // 1. Every file to a new temporary beside its target.
        let mut staged: Vec<(PathBuf, PathBuf)> = Vec::new();
        let written = self.files.iter().try_for_each(|(path, bytes)| {
            if path.is_dir() {
                return Err(StudyError::Io {
                    path: path.clone(),
                    source: std::io::Error::other("a directory is in the way"),
                });
            }
            if let Some(dir) = path.parent() {
                fs.create_dir_all(dir).map_err(io(dir))?;
            }
            let tmp = temporary(path, fs, bytes).map_err(io(path))?;
            staged.push((tmp, path.clone()));
            Ok(())
        });
        if let Err(e) = written {
            for (tmp, _) in &staged {
                let _ = fs.remove(tmp);
            }
            return Err(e);
        }
        // 2. Rename into place, keeping what was there until every rename succeeded.
        let mut done: Vec<(PathBuf, Option<PathBuf>)> = Vec::new();
        for (i, (tmp, path)) in staged.iter().enumerate() {
            if let Err(e) = replace(fs, tmp, path).map(|backup| done.push((path.clone(), backup))) {
                roll_back(fs, &done, &staged[i..]);
                return Err(io(path)(e));
            }
        }
        for (_, backup) in &done {
            if let Some(b) = backup {
                let _ = fs.remove(b);
            }
        }
        Ok(done.into_iter().map(|(p, _)| p).collect())
    }
}

/// Writes `bytes` to a new hidden sibling of `path` and returns its name.
fn temporary(path: &Path, fs: &mut dyn FileSystem, bytes: &[u8]) -> std::io::Result<PathBuf> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut last = None;
    for k in 0..100 {
        let tmp = path.with_file_name(format!(".tmp-{}-{k}-{name}", std::process::id()));
        match fs.write_new(&tmp, bytes) {
            Ok(()) => return Ok(tmp),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(e),
            Err(e) => {
                let _ = fs.remove(&tmp);
                return Err(e);
            }
        }
    }
    Err(last.unwrap_or_else(|| std::io::Error::other("no free temporary name")))
}

/// Moves `tmp` to `path`; an existing file is first moved aside (its backup name returned).
fn replace(fs: &mut dyn FileSystem, tmp: &Path, path: &Path) -> std::io::Result<Option<PathBuf>> {
    let backup = if path.exists() {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let b = path.with_file_name(format!(
            ".bak-{}-{}",
            std::process::id(),
            name.unwrap_or_default()
        ));
        fs.rename(path, &b)?;
        Some(b)
    } else {
        None
    };
    match fs.rename(tmp, path) {
        Ok(()) => Ok(backup),
        Err(e) => {
            if let Some(b) = &backup {
                let _ = fs.rename(b, path);
            }
            Err(e)
        }
    }
}

/// Undoes the renames `done` (restoring the earlier files) and removes the temporaries left.
fn roll_back(
    fs: &mut dyn FileSystem,
    done: &[(PathBuf, Option<PathBuf>)],
    left: &[(PathBuf, PathBuf)],
) {
    for (path, backup) in done.iter().rev() {
        let _ = fs.remove(path);
        if let Some(b) = backup {
            let _ = fs.rename(b, path);
        }
    }
    for (tmp, _) in left {
        let _ = fs.remove(tmp);
    }
}

/// Why a result could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// The CSV encoder failed.
    #[error(transparent)]
    Csv(csv::Error),
    /// The JSON encoder failed.
    #[error(transparent)]
    Json(serde_json::Error),
    /// Writing into memory failed.
    #[error(transparent)]
    Io(std::io::Error),
    /// The .npy encoder failed.
    #[error(transparent)]
    Npy(ndarray_npy::WriteNpyError),
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The real file system, except that one write fails as a full disk does (leaving a partial
    /// file) or one rename fails.
    #[derive(Default)]
    struct Faulty {
        writes: usize,
        renames: usize,
        fail_write: Option<usize>,
        fail_rename: Option<usize>,
    }

    impl FileSystem for Faulty {
        fn create_dir_all(&mut self, dir: &Path) -> std::io::Result<()> {
            RealFileSystem.create_dir_all(dir)
        }
        fn write_new(&mut self, path: &Path, bytes: &[u8]) -> std::io::Result<()> {
            self.writes += 1;
            if Some(self.writes - 1) == self.fail_write {
                RealFileSystem.write_new(path, &bytes[..bytes.len() / 2])?;
                return Err(std::io::Error::from_raw_os_error(28));
            }
            RealFileSystem.write_new(path, bytes)
        }
        fn rename(&mut self, from: &Path, to: &Path) -> std::io::Result<()> {
            self.renames += 1;
            if Some(self.renames - 1) == self.fail_rename {
                return Err(std::io::Error::other("rename refused"));
            }
            RealFileSystem.rename(from, to)
        }
        fn remove(&mut self, path: &Path) -> std::io::Result<()> {
            RealFileSystem.remove(path)
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("crank-output-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn listing(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<(String, Vec<u8>)> = walk(dir)
            .into_iter()
            .map(|p| {
                let bytes = std::fs::read(&p).unwrap();
                (p.strip_prefix(dir).unwrap().display().to_string(), bytes)
            })
            .collect();
        v.sort();
        v
    }

    fn walk(dir: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
        out
    }

    fn set(root: &Path, tag: &str) -> OutputSet {
        let mut s = OutputSet::new(root);
        s.add("a.csv", format!("first {tag}").into_bytes()).unwrap();
        s.add("data/b.json", format!("second {tag}").into_bytes())
            .unwrap();
        s.add("c.txt", format!("third {tag}").into_bytes()).unwrap();
        s
    }

    #[test]
    fn a_full_disk_at_any_file_leaves_the_earlier_set_whole_and_no_temporaries() {
        for k in 0..3 {
            let root = scratch(&format!("full-{k}"));
            set(&root, "old").commit().unwrap();
            let before = listing(&root);
            let mut fs = Faulty {
                fail_write: Some(k),
                ..Faulty::default()
            };
            let err = set(&root, "new").commit_to(&mut fs).unwrap_err();
            assert!(matches!(err, StudyError::Io { .. }), "{err}");
            assert_eq!(listing(&root), before, "full disk at write {k}");
        }
    }

    #[test]
    fn a_failed_rename_restores_every_file_already_replaced() {
        // Each replacement is two renames (the old file aside, the new one in): fail each.
        for k in 0..6 {
            let root = scratch(&format!("rename-{k}"));
            set(&root, "old").commit().unwrap();
            let before = listing(&root);
            let mut fs = Faulty {
                fail_rename: Some(k),
                ..Faulty::default()
            };
            assert!(set(&root, "new").commit_to(&mut fs).is_err());
            assert_eq!(listing(&root), before, "rename {k} failed");
        }
        // A directory in the way of a target is found before anything is replaced.
        let root = scratch("rename-dir");
        set(&root, "old").commit().unwrap();
        std::fs::remove_file(root.join("c.txt")).unwrap();
        std::fs::create_dir_all(root.join("c.txt/inside")).unwrap();
        let before = listing(&root);
        assert!(set(&root, "new").commit().is_err());
        assert_eq!(listing(&root), before);
    }

    #[test]
    fn names_outside_the_folder_and_twice_in_a_set_are_refused() {
        let mut s = OutputSet::new(Path::new("out"));
        for bad in ["../x", "/etc/x", "", "a/../../b", "./"] {
            assert!(
                matches!(
                    s.add(bad, Vec::new()),
                    Err(StudyError::OutsideOutput { .. })
                ),
                "{bad:?}"
            );
        }
        s.add("x.csv", Vec::new()).unwrap();
        assert!(matches!(
            s.add("x.csv", Vec::new()),
            Err(StudyError::DuplicateOutput { .. })
        ));
        for bad in ["", "../../x", "/abs", "a/b", "..", ".hidden", "a\0b"] {
            assert!(check_name("name", bad).is_err(), "{bad:?}");
        }
        check_name("name", "fig15").unwrap();
    }

    #[test]
    fn a_commit_replaces_the_earlier_files_and_keeps_no_backups() {
        let root = scratch("replace");
        set(&root, "old").commit().unwrap();
        let written = set(&root, "new").commit().unwrap();
        assert_eq!(written.len(), 3);
        let now = listing(&root);
        assert_eq!(now.len(), 3, "{now:?}");
        assert!(now
            .iter()
            .all(|(_, b)| String::from_utf8_lossy(b).ends_with("new")));
    }
}
