//! Scene files (TOML) -> validated descriptions -> built models, and the generators that
//! write scenes (hard-sphere gas). A scene names only what it uses; unknown keys and
//! impossible values are rejected with the file, the key and the reason.

pub mod draw;
pub mod gas;
pub mod hash;
pub mod locate;
pub mod spec;

pub use spec::{load_scene, parse_scene, Scene, SceneError};

/// Whether a scene text describes a Cell-DEVS space (a top-level `[celldevs]` table); such
/// scenes are read, built and run by [`crate::celldevs::scene`].
pub fn is_celldevs(text: &str) -> bool {
    crate::celldevs::scene::is_celldevs(text)
}
