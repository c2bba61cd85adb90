//! Cell-DEVS: a published example with a known result (Conway's Life), the block-rotation
//! diffusion against its exact variance, conservation of the nerve terminal's particles at
//! every generation, and identity across engines, thread counts and block sizes.

use std::sync::Arc;

use tps_devs::celldevs::observe::{grid, totals};
use tps_devs::celldevs::pnt::{self, PntRates, PntRule};
use tps_devs::celldevs::scene::{self, pnt_contents, released, Model};
use tps_devs::celldevs::{Border, CellSpace, CellState, DelayKind};
use tps_devs::devs::{Engine, NoObserver, Simulator, Time};

const LIFE: &str = r#"
[celldevs]
width = WIDTH
height = HEIGHT
border = "BORDER"
block = [BX, BY]
until = 200

[celldevs.rules]
neighbourhood = "moore"
states = 2
rows = [
  { result = 1, delay = 1, condition = "(0,0) == 1 && (count(1) == 2 || count(1) == 3)" },
  { result = 1, delay = 1, condition = "(0,0) == 0 && count(1) == 3" },
  { result = 0, delay = 1, condition = "true" },
]

[celldevs.initial]
cells = CELLS
"#;

fn life(w: i32, h: i32, border: &str, block: (i32, i32), cells: &[(i32, i32)]) -> Model {
    let list: Vec<String> = cells
        .iter()
        .map(|(x, y)| format!("[{x}, {y}, 1]"))
        .collect();
    let text = LIFE
        .replace("WIDTH", &w.to_string())
        .replace("HEIGHT", &h.to_string())
        .replace("BORDER", border)
        .replace("BX", &block.0.to_string())
        .replace("BY", &block.1.to_string())
        .replace("CELLS", &format!("[{}]", list.join(", ")));
    let s = scene::parse(&text, "life.toml").unwrap();
    scene::build(&s, "life.toml", None).unwrap()
}

fn at(sim: &mut Simulator<tps_devs::celldevs::CellMsg>, t: u64) {
    sim.run_until(Time::new(t as f64).unwrap(), &mut NoObserver)
        .unwrap();
}

#[test]
fn a_life_glider_crosses_a_torus_and_comes_back() {
    // The glider moves one cell diagonally every 4 generations: after 4 it is the same
    // shape shifted by (1, 1); on a 20 x 20 torus it is back where it started after 80.
    let glider = [(1, 0), (2, 1), (0, 2), (1, 2), (2, 2)];
    let m = life(20, 20, "wrapped", (7, 6), &glider);
    let mut sim = scene::simulator(&m, Engine::Sequential).unwrap();
    let start = grid(&sim, &m.space, 0);
    at(&mut sim, 4);
    let g4 = grid(&sim, &m.space, 0);
    for y in 0..20 {
        for x in 0..20 {
            let from = start[(((y + 19) % 20) * 20 + (x + 19) % 20) as usize];
            assert_eq!(g4[(y * 20 + x) as usize], from, "cell ({x}, {y}) after 4");
        }
    }
    at(&mut sim, 80);
    assert_eq!(grid(&sim, &m.space, 0), start);
    assert_eq!(totals(&sim, &m.space, 0).counts[1], 5);
}

#[test]
fn only_cells_whose_neighbourhood_changed_are_evaluated() {
    // A glider on a 64 x 64 torus: after the start (every cell evaluated once), the cells
    // evaluated at generation t are exactly those with a cell changed at t in their Moore
    // neighbourhood, computed here from consecutive grids.
    let glider = [(1, 0), (2, 1), (0, 2), (1, 2), (2, 2)];
    let m = life(64, 64, "wrapped", (16, 16), &glider);
    let mut sim = scene::simulator(&m, Engine::Sequential).unwrap();
    let start = totals(&sim, &m.space, 0).updates;
    assert_eq!(start, 64 * 64);
    let mut prev = grid(&sim, &m.space, 0);
    let mut expect = 0;
    for t in 1..=40 {
        at(&mut sim, t);
        let g = grid(&sim, &m.space, 0);
        let changed = |x: i32, y: i32| {
            let i = (y.rem_euclid(64) * 64 + x.rem_euclid(64)) as usize;
            g[i] != prev[i]
        };
        for y in 0..64 {
            for x in 0..64 {
                if (-1..=1).any(|dy| (-1..=1).any(|dx| changed(x + dx, y + dy))) {
                    expect += 1;
                }
            }
        }
        prev = g;
    }
    assert_eq!(totals(&sim, &m.space, 0).updates - start, expect);
    assert!(expect < 40 * 100, "{expect}");
}

#[test]
fn diehard_dies_out_after_exactly_130_generations() {
    // Diehard (7 cells) vanishes at generation 130 and not before (Conway's Life).
    let cells = [
        (36, 30),
        (30, 31),
        (31, 31),
        (31, 32),
        (35, 32),
        (36, 32),
        (37, 32),
    ];
    for (block, delay) in [
        ((16, 16), DelayKind::Transport),
        ((64, 64), DelayKind::Transport),
        ((1, 1), DelayKind::Transport),
        ((16, 16), DelayKind::Inertial),
    ] {
        let mut m = life(64, 64, "walled", block, &cells);
        m.space.delay = delay;
        let mut sim = scene::simulator(&m, Engine::Sequential).unwrap();
        at(&mut sim, 129);
        assert!(
            totals(&sim, &m.space, 0).counts[1] > 0,
            "alive at 129, blocks {block:?}"
        );
        at(&mut sim, 130);
        assert_eq!(totals(&sim, &m.space, 0).counts[1], 0, "blocks {block:?}");
    }
}

#[test]
fn the_scene_file_of_diehard_runs_to_its_end() {
    let text = std::fs::read_to_string("scenes/celldevs/life-diehard.toml").unwrap();
    let s = scene::parse(&text, "life-diehard.toml").unwrap();
    let m = scene::build(&s, "life-diehard.toml", None).unwrap();
    let mut sim = scene::simulator(&m, Engine::Sequential).unwrap();
    at(&mut sim, 130);
    assert_eq!(totals(&sim, &m.space, 0).counts[1], 0);
}

fn rates(p_move: f64) -> PntRates {
    PntRates {
        p_bind: 0.5,
        p_unbind: 0.01,
        p_recover: 0.02,
        p_move_synapsin: p_move,
        p_move_vesicle: 0.3,
        p_release: 0.3,
    }
}

#[test]
fn block_rotation_spreads_a_cloud_by_one_cell_squared_per_axis_per_generation() {
    // With every block turning, each particle steps one cell along x or y each generation,
    // and E[(1/M) sum (x_i(N) - c)^2] - E[(1/M) sum (x_i(1) - c)^2] = N - 1 exactly, per
    // axis, for any constant c (docs/celldevs.md derives it). A 20 x 20 square of synapsin
    // in a 256 x 256 torus, 100 generations, 24 seeds, both axes.
    let (w, h, n) = (256, 256, 101u64);
    let rule = Arc::new(PntRule {
        rates: rates(1.0),
        width: w,
        height: h,
    });
    let mut init = vec![pnt::EMPTY; (w * h) as usize];
    for y in 118..138 {
        for x in 118..138 {
            init[(y * w + x) as usize] = pnt::SYNAPSIN;
        }
    }
    let c = 128.0;
    let spread = |g: &[CellState]| {
        let (mut sx, mut sy, mut m) = (0.0, 0.0, 0.0);
        for (i, &s) in g.iter().enumerate() {
            if pnt::is_synapsin(pnt::content(s)) {
                let (x, y) = ((i as i32 % w) as f64, (i as i32 / w) as f64);
                sx += (x - c) * (x - c);
                sy += (y - c) * (y - c);
                m += 1.0;
            }
        }
        assert_eq!(m, 400.0);
        (sx / m, sy / m)
    };
    let mut d = Vec::new();
    for seed in 0..24 {
        let space = CellSpace {
            name: "space".into(),
            width: w,
            height: h,
            border: Border::Wrapped,
            delay: DelayKind::Transport,
            block: (64, 64),
            inputs: vec![],
            seed,
        };
        let mut sim = Simulator::new(
            space.build(rule.clone(), &init, Time::ZERO).unwrap(),
            Engine::Sequential,
        )
        .unwrap();
        at(&mut sim, 1);
        let (x1, y1) = spread(&grid(&sim, &space, 0));
        at(&mut sim, n);
        let (xn, yn) = spread(&grid(&sim, &space, 0));
        d.push(xn - x1);
        d.push(yn - y1);
    }
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let var = d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (d.len() - 1) as f64;
    let se = (var / d.len() as f64).sqrt();
    let expect = (n - 1) as f64;
    assert!(se < 0.05 * expect, "standard error {se} too large to test");
    assert!(
        (mean - expect).abs() < 4.0 * se,
        "spread grew by {mean} ± {se}, theory {expect}"
    );
}

fn small_pnt(block: (i32, i32), interval: u64) -> Model {
    let text = std::fs::read_to_string("scenes/celldevs-pnt.toml").unwrap();
    let mut s = scene::parse(&text, "celldevs-pnt.toml").unwrap();
    s.celldevs.width = 64;
    s.celldevs.height = 64;
    s.celldevs.block = [block.0, block.1];
    let p = s.celldevs.pnt.as_mut().unwrap();
    p.compartment.radius = 30.0;
    p.compartment.vesicles = 120;
    p.compartment.synapsin = 300;
    p.action_potentials.first = 40;
    p.action_potentials.interval = interval;
    scene::build(&s, "celldevs-pnt.toml", None).unwrap()
}

#[test]
fn the_nerve_terminal_conserves_synapsin_and_vesicles_at_every_generation() {
    let m = small_pnt((16, 16), 30);
    let mut sim = scene::simulator(&m, Engine::Sequential).unwrap();
    let c0 = pnt_contents(&totals(&sim, &m.space, 0));
    let syn0 = c0[pnt::SYNAPSIN as usize];
    let ves0 = c0[pnt::VESICLE as usize];
    assert_eq!((syn0, ves0), (300, 120));
    let (mut bound_seen, mut released_seen) = (false, 0);
    for t in 1..=300 {
        at(&mut sim, t);
        let tot = totals(&sim, &m.space, 0);
        let c = pnt_contents(&tot);
        let syn = c[pnt::SYNAPSIN as usize]
            + c[pnt::SYNAPSIN_BOUND as usize]
            + c[pnt::SYNAPSIN_PHOSPHORYLATED as usize];
        let ves = c[pnt::VESICLE as usize] + c[pnt::VESICLE_BOUND as usize];
        let rel = released(&tot);
        assert_eq!(syn, syn0, "synapsin at t = {t}");
        assert_eq!(ves + rel, ves0, "vesicles + released at t = {t}");
        // The grid, read cell by cell, agrees with the blocks' counts.
        let g = grid(&sim, &m.space, 0);
        let direct = g
            .iter()
            .filter(|&&s| pnt::is_vesicle(pnt::content(s)))
            .count() as u64;
        assert_eq!(direct, ves, "t = {t}");
        bound_seen |= c[pnt::VESICLE_BOUND as usize] > 0;
        released_seen = rel;
    }
    assert!(
        bound_seen && released_seen > 0,
        "bonds and releases happened"
    );
}

fn fingerprint(m: &Model, engine: Engine, until: u64) -> (u64, u64, Vec<CellState>, u64) {
    let mut sim = scene::simulator(m, engine).unwrap();
    at(&mut sim, until);
    let tot = totals(&sim, &m.space, 0);
    (
        sim.trace().unwrap().hash(),
        tot.change_digest,
        grid(&sim, &m.space, 0),
        sim.stats().parallel_phases,
    )
}

#[test]
fn parallel_engines_commit_the_sequential_trace_at_1_2_3_4_and_8_threads() {
    let m = small_pnt((16, 16), 25);
    let (hash, digest, g, _) = fingerprint(&m, Engine::Sequential, 120);
    for threads in [1, 2, 3, 4, 8] {
        let (h, d, g2, phases) = fingerprint(
            &m,
            Engine::Parallel {
                threads,
                threshold: 0,
            },
            120,
        );
        assert_eq!(h, hash, "{threads} threads");
        assert_eq!(d, digest, "{threads} threads");
        assert!(g2 == g, "{threads} threads: grids differ");
        assert!(
            threads == 1 || phases > 0,
            "{threads} threads used no worker"
        );
    }
}

#[test]
fn blocks_of_any_size_give_the_coupled_model_of_single_cells() {
    // 1 x 1 blocks are Wainer's coupled model of cells, one atomic model per cell; larger
    // blocks (dividing the grid or not) must commit the same changes at the same instants.
    let (_, digest, g, _) = fingerprint(&small_pnt((1, 1), 25), Engine::Sequential, 60);
    for block in [(16, 16), (7, 5), (64, 64)] {
        let (_, d, g2, _) = fingerprint(&small_pnt(block, 25), Engine::Sequential, 60);
        assert_eq!(d, digest, "blocks {block:?}");
        assert!(g2 == g, "blocks {block:?}: grids differ");
    }
}

#[test]
fn a_zero_delay_oscillation_stops_with_a_livelock_error() {
    // A blinker whose rows have delay 0 oscillates at t = 0 for ever: the run must stop
    // with the kernel's livelock error, not hang.
    let text = LIFE
        .replace("delay = 1", "delay = 0")
        .replace("WIDTH", "16")
        .replace("HEIGHT", "16")
        .replace("BORDER", "walled")
        .replace("BX", "8")
        .replace("BY", "8")
        .replace("CELLS", "[[7, 8, 1], [8, 8, 1], [9, 8, 1]]");
    let m = scene::build(
        &scene::parse(&text, "blink.toml").unwrap(),
        "blink.toml",
        None,
    )
    .unwrap();
    let mut sim = scene::simulator(&m, Engine::Sequential).unwrap();
    let e = sim
        .run_until(Time::new(1.0).unwrap(), &mut NoObserver)
        .unwrap_err();
    assert!(e.to_string().contains("livelock"), "{e}");
}

#[test]
fn bad_scenes_are_refused_naming_the_file_and_key() {
    let base = std::fs::read_to_string("scenes/celldevs/life-diehard.toml").unwrap();
    let cases = [
        (
            "(0,0) == 1 && (count",
            "(2,0) == 1 && (count",
            "celldevs.rules.rows[0].condition",
            "outside the neighbourhood",
        ),
        (
            "{ result = 0, delay = 1",
            "{ result = 5, delay = 1",
            "celldevs.rules.rows[2].result",
            "out of range",
        ),
        (
            "[36, 30, 1]",
            "[36, 30, 7]",
            "celldevs.initial.cells[0]",
            "out of range",
        ),
        (
            "[36, 30, 1]",
            "[99, 30, 1]",
            "celldevs.initial.cells[0]",
            "outside",
        ),
        (
            "width = 64\nheight = 64",
            "width = 200000\nheight = 200000",
            "celldevs.width",
            "are supported",
        ),
        (
            "width = 64\nheight = 64",
            "width = 46000\nheight = 46000",
            "celldevs.width",
            "memory",
        ),
        (
            "block = [16, 16]",
            "block = [0, 16]",
            "celldevs.block",
            "at least 1",
        ),
        (
            "border = \"walled\"",
            "border = \"round\"",
            "celldevs.border",
            "walled or wrapped",
        ),
        (
            "until = 140",
            "until = 140\nspeed = 3",
            "life-diehard.toml",
            "speed",
        ),
    ];
    for (from, to, key, reason) in cases {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let e = scene::parse(&text, "life-diehard.toml")
            .and_then(|s| scene::build(&s, "life-diehard.toml", None))
            .err()
            .unwrap_or_else(|| panic!("{to}: accepted"));
        assert!(e.starts_with("life-diehard.toml"), "{e}");
        assert!(e.contains(key) && e.contains(reason), "{to}: {e}");
    }
}
