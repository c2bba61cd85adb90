//! What the nerve-terminal tests share: a small terminal, scratch folders, PNG sizes.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tps-devs-pnt-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

pub fn decode_png(path: &Path) -> (u32, u32) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    (info.width, info.height)
}

/// A small terminal for sweeps and options: 20 vesicles and 60 synapsin near the active
/// zone of a 200 nm sphere, one action potential at 100.
pub const TINY: &str = r#"
seed = 7

[space]
sphere = { radius = 200.0 }

[[species]]
name = "vesicle"
radius = 20.0
valence = 6
ri = { rate = 1.0, kt = 30.0 }

[[species]]
name = "synapsin"
radius = 5.0
mass = 0.25
valence = 2
ri = { rate = 1.0, kt = 30.0 }

[[generate]]
species = "vesicle"
count = 20
kt = 30.0
within = { center = [0.0, 0.0, -80.0], radius = 110.0 }

[[generate]]
species = "synapsin"
count = 60
kt = 30.0
within = { center = [0.0, 0.0, -80.0], radius = 110.0 }

[[binding]]
species = ["synapsin", "vesicle"]
probability = 0.5
length = 31.0
off_rate = 0.0005

[[docking]]
species = "vesicle"
axis = [0.0, 0.0, -1.0]
cap_radius = 80.0
probability = 1.0
length = 6.0
off_rate = 0.0005

[pnt]
vesicle = "vesicle"
synapsin = "synapsin"
until = 140.0
sample_interval = 5.0
action_potential_times = [100.0]
release_probability = 1.0
fusion_delay = 2.0
affinity_recovery_rate = 0.05
"#;
