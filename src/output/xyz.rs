//! Extended XYZ trajectories, one frame per snapshot, readable by ASE and OVITO.
//!
//! Each frame is an atom-count line, a key=value line
//! (`Lattice="..." Properties=species:S:1:pos:R:3:radius:R:1:present:I:1:name:S:1 Time=...
//! SceneOrigin="..." pbc="F F F"`) and one line per particle: an element symbol, x y z,
//! radius, `present` (0 once a particle has left the system, e.g. a fused vesicle) and the
//! scene's species name. Readers take the first column for a chemical element, so it holds
//! ASE's dummy symbol `X`, and the species name has a column of its own.
//!
//! The cell's corner is the origin of the file's coordinates: ASE ignores an `Origin` key,
//! so positions are written relative to the corner, inside the cell `[0, L]³` that
//! `Lattice` spans (its three vectors one after the other), and `SceneOrigin` says where
//! the corner lies in the scene's coordinates. [`read_xyz`] adds it back.
//!
//! The atom count stays constant over the file, because viewers match particles across
//! frames by their line order; removed particles stay as lines with `present = 0` rather
//! than disappearing. The file is written to a temporary file and renamed into place by
//! [`XyzWriter::finish`], so an aborted run leaves no truncated trajectory.

use super::atomic::AtomicFile;
use super::numfmt::format_f64;
use super::OutputError;
use crate::devs::Fnv64;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};

/// The element symbol of every particle: ASE's dummy atom (the particles are not atoms).
pub const SYMBOL: &str = "X";

/// The simulation cell written on each frame's second line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct XyzCell {
    /// Corner of the cell in scene coordinates (`SceneOrigin=`; the file's coordinates
    /// start there).
    pub origin: [f64; 3],
    /// The three cell vectors (`Lattice=`).
    pub vectors: [[f64; 3]; 3],
    /// Periodic along each cell vector (`pbc=`).
    pub pbc: [bool; 3],
}

impl XyzCell {
    /// A non-periodic axis-aligned box from `min` to `max`, e.g. the cube around a spherical
    /// compartment.
    pub fn aligned_box(min: [f64; 3], max: [f64; 3]) -> Self {
        Self {
            origin: min,
            vectors: [
                [max[0] - min[0], 0.0, 0.0],
                [0.0, max[1] - min[1], 0.0],
                [0.0, 0.0, max[2] - min[2]],
            ],
            pbc: [false; 3],
        }
    }
}

/// One particle in a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct XyzAtom<'a> {
    /// Species name; no whitespace (it is one column).
    pub species: &'a str,
    /// Centre position.
    pub pos: [f64; 3],
    /// Radius.
    pub radius: f64,
    /// False once the particle has been removed (fused, escaped).
    pub present: bool,
}

/// Streams frames of a fixed atom count to an extended XYZ file; the file appears only on
/// [`finish`](XyzWriter::finish).
pub struct XyzWriter {
    file: AtomicFile,
    atom_count: usize,
    cell: XyzCell,
    frames: usize,
    /// Bytes written so far and their FNV-1a hash: what a checkpoint records, so that a
    /// resumed run can check the file it appends to.
    bytes: u64,
    hash: Fnv64,
    // Reused across frames: one formatted line at a time keeps memory flat.
    line: String,
}

impl XyzWriter {
    /// Starts a trajectory at `path` whose frames all hold `atom_count` particles.
    pub fn create(path: &Path, atom_count: usize, cell: XyzCell) -> Result<Self, OutputError> {
        let finite = cell.origin.iter().chain(cell.vectors.iter().flatten());
        if finite.clone().any(|v| !v.is_finite()) {
            return Err(OutputError::new(path, "XYZ cell has a non-finite entry"));
        }
        Ok(Self {
            file: AtomicFile::create(path)?,
            atom_count,
            cell,
            frames: 0,
            bytes: 0,
            hash: Fnv64::new(),
            line: String::new(),
        })
    }

    /// A trajectory at `path` continuing the one at `from` (often the same file) after the
    /// frames `progress` records (taken by [`XyzWriter::publish`] at a checkpoint): `from`
    /// must start with exactly those bytes, which are kept; anything after them (frames of a
    /// run that went on past the checkpoint) is dropped. Nothing at `path` changes until
    /// [`finish`](XyzWriter::finish).
    pub fn resume(
        from: &Path,
        path: &Path,
        atom_count: usize,
        cell: XyzCell,
        progress: &XyzProgress,
    ) -> Result<Self, OutputError> {
        let mut w = Self::create(path, atom_count, cell)?;
        let mut src = std::fs::File::open(from).map_err(|e| {
            OutputError::io(
                from,
                "opening the trajectory to append to after a resume",
                e,
            )
        })?;
        let mut left = progress.bytes;
        let mut buf = vec![0u8; 1 << 16];
        while left > 0 {
            let want = buf.len().min(left as usize);
            let got = src
                .read(&mut buf[..want])
                .map_err(|e| OutputError::io(from, "reading", e))?;
            if got == 0 {
                return Err(OutputError::new(
                    from,
                    format!(
                        "the trajectory is {} bytes long, but the checkpoint's {} frames take {} bytes: \
                         it is not the file this run wrote",
                        progress.bytes - left,
                        progress.frames,
                        progress.bytes
                    ),
                ));
            }
            w.put(&buf[..got])?;
            left -= got as u64;
        }
        if w.hash != progress.hash {
            return Err(OutputError::new(
                from,
                format!(
                    "its first {} frames differ from those the checkpoint recorded: it is not \
                     the file this run wrote",
                    progress.frames
                ),
            ));
        }
        w.frames = progress.frames;
        Ok(w)
    }

    /// Appends raw bytes, keeping the count and hash.
    fn put(&mut self, bytes: &[u8]) -> Result<(), OutputError> {
        self.file.charge(bytes.len() as u64)?;
        self.file
            .writer()
            .write_all(bytes)
            .map_err(|e| OutputError::io(self.file.target(), "writing trajectory frame", e))?;
        self.bytes += bytes.len() as u64;
        self.hash.write(bytes);
        Ok(())
    }

    /// Where the trajectory stands.
    pub fn progress(&self) -> XyzProgress {
        XyzProgress {
            frames: self.frames,
            bytes: self.bytes,
            hash: self.hash,
        }
    }

    /// Puts the frames so far at the target path, whole (a checkpoint's companion: a run
    /// killed afterwards still leaves the trajectory up to its last checkpoint, which a
    /// resume appends to), and keeps writing.
    pub fn publish(&mut self) -> Result<XyzProgress, OutputError> {
        let target = self.file.target().to_path_buf();
        self.file
            .writer()
            .flush()
            .map_err(|e| OutputError::io(&target, "flushing", e))?;
        let temp = self.file.temp().to_path_buf();
        let bytes = self.bytes;
        super::atomic::write_atomic(&target, |w| {
            let mut f = std::fs::File::open(&temp)?.take(bytes);
            std::io::copy(&mut f, w).map(|_| ())
        })?;
        Ok(self.progress())
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Appends a frame at simulated time `time`. Fails (leaving the file as it was before
    /// this call, in memory and on disk) if the atom count differs from the writer's, a species
    /// name is empty or has whitespace, or a number is not finite.
    pub fn write_frame(&mut self, time: f64, atoms: &[XyzAtom<'_>]) -> Result<(), OutputError> {
        let path = self.file.target().to_path_buf();
        let frame = self.frames + 1;
        if atoms.len() != self.atom_count {
            return Err(OutputError::new(
                path,
                format!(
                    "frame {frame} has {} atoms but the trajectory has {} per frame",
                    atoms.len(),
                    self.atom_count
                ),
            ));
        }
        if !time.is_finite() {
            return Err(OutputError::new(
                path,
                format!("frame {frame} has non-finite time {time}"),
            ));
        }
        for (i, a) in atoms.iter().enumerate() {
            if a.species.is_empty() || a.species.contains(char::is_whitespace) {
                return Err(OutputError::new(
                    path,
                    format!(
                        "frame {frame}, atom {i}: species name {:?} must be non-empty without spaces",
                        a.species
                    ),
                ));
            }
            if a.pos.iter().any(|v| !v.is_finite()) || !a.radius.is_finite() {
                return Err(OutputError::new(
                    path,
                    format!(
                        "frame {frame}, atom {i} ({}): non-finite position {:?} or radius {}",
                        a.species, a.pos, a.radius
                    ),
                ));
            }
        }
        let c = &self.cell;
        let corner = c.origin;
        let v = |x: f64| format_f64(x);
        let lattice: Vec<String> = c.vectors.iter().flatten().map(|&x| v(x)).collect();
        let origin: Vec<String> = c.origin.iter().map(|&x| v(x)).collect();
        let pbc: Vec<&str> = c.pbc.iter().map(|&p| if p { "T" } else { "F" }).collect();
        let header = format!(
            "{}\nLattice=\"{}\" Properties=species:S:1:pos:R:3:radius:R:1:present:I:1:name:S:1 Time={} SceneOrigin=\"{}\" pbc=\"{}\"\n",
            self.atom_count,
            lattice.join(" "),
            v(time),
            origin.join(" "),
            pbc.join(" ")
        );
        self.put(header.as_bytes())?;
        let mut line = std::mem::take(&mut self.line);
        for a in atoms {
            line.clear();
            line.push_str(SYMBOL);
            for (x, o) in a.pos.iter().zip(corner) {
                line.push(' ');
                line.push_str(&format_f64(x - o));
            }
            line.push(' ');
            line.push_str(&format_f64(a.radius));
            line.push_str(if a.present { " 1 " } else { " 0 " });
            line.push_str(a.species);
            line.push('\n');
            if let Err(e) = self.put(line.as_bytes()) {
                self.line = line;
                return Err(e);
            }
        }
        self.line = line;
        self.frames += 1;
        Ok(())
    }

    /// Flushes, syncs and renames the trajectory into place; returns its path.
    pub fn finish(self) -> Result<PathBuf, OutputError> {
        let path = self.file.target().to_path_buf();
        self.file.commit()?;
        Ok(path)
    }
}

/// How far a trajectory has been written: frames, bytes and their FNV-1a hash.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct XyzProgress {
    pub frames: usize,
    pub bytes: u64,
    pub hash: Fnv64,
}

/// One frame read back by [`read_xyz`].
#[derive(Clone, Debug, PartialEq)]
pub struct XyzFrame {
    /// The `Time=` value, if the frame has one.
    pub time: Option<f64>,
    /// The whole second line.
    pub comment: String,
    /// (species, position, radius, present) per atom, positions in scene coordinates (the
    /// file's plus `SceneOrigin`); the species is the `name` column where there is one,
    /// else the first; radius and present default to 0 and true when a file has only the
    /// basic four columns.
    pub atoms: Vec<(String, [f64; 3], f64, bool)>,
}

/// The three numbers of a `KEY="a b c"` entry of a frame's second line.
fn triple(comment: &str, key: &str) -> Option<[f64; 3]> {
    let rest = comment.split(&format!("{key}=\"")).nth(1)?;
    let nums: Vec<f64> = rest
        .split('"')
        .next()?
        .split_whitespace()
        .map(|s| s.parse().ok())
        .collect::<Option<_>>()?;
    nums.try_into().ok()
}

/// Reads every frame of an XYZ file (basic or in this module's extended layout). Meant for
/// tests and small files: it holds the whole trajectory in memory.
pub fn read_xyz(path: &Path) -> Result<Vec<XyzFrame>, OutputError> {
    let file = std::fs::File::open(path).map_err(|e| OutputError::io(path, "opening", e))?;
    let mut lines = BufReader::new(file).lines().enumerate();
    let mut next = |what: &str| -> Result<Option<(usize, String)>, OutputError> {
        match lines.next() {
            None => Ok(None),
            Some((i, Ok(l))) => Ok(Some((i + 1, l))),
            Some((i, Err(e))) => Err(OutputError::io(
                path,
                &format!("reading {what} (line {})", i + 1),
                e,
            )),
        }
    };
    let bad = |line: usize, why: String| OutputError::new(path, format!("line {line}: {why}"));
    let mut frames = Vec::new();
    while let Some((ln, count_line)) = next("atom count")? {
        if count_line.trim().is_empty() {
            // Tolerate trailing blank lines at the end of the file.
            continue;
        }
        let n: usize = count_line
            .trim()
            .parse()
            .map_err(|_| bad(ln, format!("expected an atom count, found {count_line:?}")))?;
        let (_, comment) = next("comment")?
            .ok_or_else(|| bad(ln, "file ends before the frame's comment line".into()))?;
        let origin = triple(&comment, "SceneOrigin").unwrap_or([0.0; 3]);
        let mut atoms = Vec::with_capacity(n);
        for k in 0..n {
            let (ln, l) = next("atom")?.ok_or_else(|| {
                bad(
                    ln,
                    format!("frame {} ends after {k} of {n} atoms", frames.len() + 1),
                )
            })?;
            let cols: Vec<&str> = l.split_whitespace().collect();
            if cols.len() < 4 {
                return Err(bad(
                    ln,
                    format!("atom line has {} columns, need at least 4", cols.len()),
                ));
            }
            let num = |s: &str| {
                s.parse::<f64>()
                    .map_err(|_| bad(ln, format!("{s:?} is not a number")))
            };
            let pos = [
                num(cols[1])? + origin[0],
                num(cols[2])? + origin[1],
                num(cols[3])? + origin[2],
            ];
            let radius = cols.get(4).map(|s| num(s)).transpose()?.unwrap_or(0.0);
            let present = match cols.get(5) {
                None | Some(&"1") => true,
                Some(&"0") => false,
                Some(s) => return Err(bad(ln, format!("present flag {s:?} is not 0 or 1"))),
            };
            let name = cols.get(6).unwrap_or(&cols[0]);
            atoms.push((name.to_string(), pos, radius, present));
        }
        let time = comment
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix("Time="))
            .and_then(|t| t.parse().ok());
        frames.push(XyzFrame {
            time,
            comment,
            atoms,
        });
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::testutil::scratch_dir;

    fn atoms(shift: f64, removed: usize) -> Vec<XyzAtom<'static>> {
        (0..5)
            .map(|i| XyzAtom {
                species: if i % 2 == 0 { "vesicle" } else { "synapsin" },
                pos: [i as f64 + shift, -0.5 * i as f64, 1e-7 * i as f64],
                radius: if i % 2 == 0 { 20.0 } else { 5.0 },
                present: i != removed,
            })
            .collect()
    }

    #[test]
    fn frames_round_trip_with_ovito_header() {
        let dir = scratch_dir("xyz");
        let path = dir.join("traj.xyz");
        let cell = XyzCell::aligned_box([-500.0; 3], [500.0; 3]);
        let mut w = XyzWriter::create(&path, 5, cell).unwrap();
        w.write_frame(0.0, &atoms(0.0, 99)).unwrap();
        w.write_frame(620.5, &atoms(0.25, 2)).unwrap();
        w.write_frame(900.0, &atoms(0.5, 2)).unwrap();
        assert_eq!(w.frames(), 3);
        // Not visible until finished.
        assert!(!path.exists());
        assert_eq!(w.finish().unwrap(), path);

        let frames = read_xyz(&path).unwrap();
        assert_eq!(frames.len(), 3);
        assert!(frames.iter().all(|f| f.atoms.len() == 5));
        assert_eq!(
            frames.iter().map(|f| f.time).collect::<Vec<_>>(),
            vec![Some(0.0), Some(620.5), Some(900.0)]
        );
        let c = &frames[1].comment;
        assert!(c.contains("Lattice=\"1000 0 0 0 1000 0 0 0 1000\""), "{c}");
        assert!(c.contains(" SceneOrigin=\"-500 -500 -500\""), "{c}");
        assert!(!c.contains(" Origin="), "ASE ignores Origin: {c}");
        assert!(
            c.contains("Properties=species:S:1:pos:R:3:radius:R:1:present:I:1:name:S:1"),
            "{c}"
        );
        // On file: the dummy element, positions from the cell's corner, the species name.
        let text = std::fs::read_to_string(&path).unwrap();
        let line = text.lines().nth(2 + 7 + 2).unwrap();
        assert_eq!(line, "X 502.25 499 500.0000002 20 0 vesicle");
        assert!(c.contains("pbc=\"F F F\""), "{c}");
        let (sp, pos, r, present) = &frames[1].atoms[2];
        assert_eq!(sp, "vesicle");
        // Scene coordinates again, to the rounding of a shift by 500.
        for (got, want) in pos.iter().zip([2.25, -1.0, 2e-7]) {
            assert!((got - want).abs() <= 500.0 * f64::EPSILON, "{pos:?}");
        }
        assert_eq!(*r, 20.0);
        assert!(!present);
        assert!(frames[0].atoms.iter().all(|a| a.3));
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            1,
            "no temp file left"
        );
    }

    #[test]
    fn wrong_atom_count_and_bad_species_are_errors() {
        let dir = scratch_dir("xyz-bad");
        let path = dir.join("t.xyz");
        let mut w = XyzWriter::create(&path, 5, XyzCell::aligned_box([0.0; 3], [1.0; 3])).unwrap();
        let err = w.write_frame(0.0, &atoms(0.0, 9)[..4]).unwrap_err();
        assert!(err.reason().contains("4 atoms"), "{err}");
        let mut a = atoms(0.0, 9);
        a[1].species = "two words";
        assert!(w
            .write_frame(0.0, &a)
            .unwrap_err()
            .reason()
            .contains("species"));
        a[1].species = "s";
        a[3].pos[0] = f64::NAN;
        assert!(w
            .write_frame(0.0, &a)
            .unwrap_err()
            .reason()
            .contains("non-finite"));
        assert_eq!(w.frames(), 0);
    }

    #[test]
    fn dropped_writer_leaves_nothing() {
        let dir = scratch_dir("xyz-drop");
        let path = dir.join("t.xyz");
        {
            let mut w =
                XyzWriter::create(&path, 5, XyzCell::aligned_box([0.0; 3], [1.0; 3])).unwrap();
            w.write_frame(1.0, &atoms(0.0, 9)).unwrap();
        }
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
    }

    #[test]
    fn reader_rejects_truncated_frame() {
        let dir = scratch_dir("xyz-trunc");
        let path = dir.join("t.xyz");
        std::fs::write(&path, "3\nTime=1\nA 0 0 0\nB 1 1 1\n").unwrap();
        let err = read_xyz(&path).unwrap_err();
        assert!(err.reason().contains("2 of 3 atoms"), "{err}");
        std::fs::write(&path, "2\n\nA 0 0 0\nB 1 1 1\n\n").unwrap();
        let frames = read_xyz(&path).unwrap();
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].time, None);
        assert!(frames[0].atoms[1].3, "basic XYZ atoms count as present");
    }
}
