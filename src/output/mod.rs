//! Output files: CSV series and event logs, extended XYZ trajectories, plots (PNG + SVG)
//! and sphere snapshots in the style of the paper's Figures 13–15.
//!
//! Everything here takes plain data (numbers, strings, colours) and writes files, so the
//! simulation side can call it without this module knowing any simulation type. Every file
//! is written atomically (temporary file, fsync, rename): a reader sees the whole file or
//! the previous one, never a half-written one. Failures come back as [`OutputError`] naming
//! the file; nothing here panics on bad input.

mod atomic;
mod cellgrid;
mod csv;
mod error;
mod fonts;
pub mod limits;
mod numfmt;
mod plot;
mod snapshot;
mod xyz;

pub use atomic::{remove_pending_temps, write_atomic, write_atomic_bytes};
pub use cellgrid::render_cell_grid;
pub use csv::{read_csv, read_series_table, EventLog, EventRecord, SeriesTable};
pub use error::OutputError;
pub use numfmt::{format_f64, number_text, seconds_text};
pub use plot::{figure15, xy_plot, Figure15Data, XySeries, PLOT_SIZE};
pub use snapshot::{render_snapshot, SnapParticle, SnapshotData};
pub use xyz::{read_xyz, XyzAtom, XyzCell, XyzFrame, XyzProgress, XyzWriter};

#[cfg(test)]
pub(crate) mod testutil {
    //! Helpers shared by this module's tests: a fresh scratch folder and a PNG decoder.
    use std::path::PathBuf;
    use std::sync::atomic::{AtomicU64, Ordering};

    static NEXT: AtomicU64 = AtomicU64::new(0);

    /// A new empty folder under the system temp dir, unique per call so parallel tests
    /// never share files.
    pub(crate) fn scratch_dir(tag: &str) -> PathBuf {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("tps-devs-output-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create scratch dir");
        dir
    }

    /// Decoded RGB8 image: (width, height, pixels row-major, 3 bytes each).
    pub(crate) fn decode_png(path: &std::path::Path) -> (u32, u32, Vec<u8>) {
        let file = std::fs::File::open(path).expect("open png");
        let decoder = png::Decoder::new(std::io::BufReader::new(file));
        let mut reader = decoder.read_info().expect("png header");
        let mut buf = vec![0; reader.output_buffer_size().expect("png size")];
        let info = reader.next_frame(&mut buf).expect("png frame");
        assert_eq!(info.color_type, png::ColorType::Rgb, "expected RGB PNG");
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    /// Keep a copy of a test image under `$TPS_DEVS_KEEP_TEST_OUTPUT` (if set) so a person
    /// can look at it; does nothing otherwise.
    pub(crate) fn keep(path: &std::path::Path) {
        if let Some(dir) = std::env::var_os("TPS_DEVS_KEEP_TEST_OUTPUT") {
            let dir = PathBuf::from(dir);
            let _ = std::fs::create_dir_all(&dir);
            if let Some(name) = path.file_name() {
                let _ = std::fs::copy(path, dir.join(name));
            }
        }
    }
}
