//! Sphere snapshots in the style of the paper's Figures 13–14: the particles projected onto
//! the x–z plane (z up, the viewer on the −y side), drawn as shaded discs from the farthest
//! to the nearest, farther ones darker, with the compartment membrane as a circle and the
//! active zone as a thick cap on it, and the time printed in a corner.
//!
//! The spheres are rasterized here directly into an RGB buffer (anti-aliased edges, a
//! simple light from the upper left, a darker rim), because plotters' circles are neither
//! shaded nor anti-aliased; plotters only draws the text, with the embedded font.

use super::atomic::write_atomic_bytes;
use super::fonts::{ensure_fonts, FAMILY};
use super::numfmt::number_text as time_text;
use super::plot::encode_png;
use super::OutputError;
use plotters::prelude::*;
use std::path::Path;

/// One particle of a snapshot.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SnapParticle {
    /// Centre position (world units, same as the membrane's).
    pub pos: [f64; 3],
    /// Radius (world units).
    pub radius: f64,
    /// Base colour, e.g. blue for vesicles, red for synapsin.
    pub color: [u8; 3],
    /// Removed particles (fused, escaped) are not drawn.
    pub present: bool,
}

/// Everything a snapshot shows.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SnapshotData {
    /// The particles, in any order (they are depth-sorted here).
    pub particles: Vec<SnapParticle>,
    /// Compartment sphere (centre, radius); it also sets the view. Without it the view fits
    /// the present particles.
    pub membrane: Option<([f64; 3], f64)>,
    /// Active zone: (centre of the cap on the membrane sphere, radius of the cap's rim).
    pub active_zone: Option<([f64; 3], f64)>,
    /// Simulated time, printed as `t = ...`.
    pub time: f64,
    /// Printed before the time (e.g. a run name, or the time unit as `µs`); may be empty.
    pub label: String,
    /// Printed in place of `t = ...` when given (the time with its unit, say).
    #[serde(default)]
    pub caption: Option<String>,
    /// Legend entries, drawn as discs of their colour with their names, bottom left.
    #[serde(default)]
    pub legend: Vec<(String, [u8; 3])>,
    /// A scale bar of this length in world units, labelled (e.g. `200 nm`), bottom right.
    #[serde(default)]
    pub scale_bar: Option<(f64, String)>,
    /// Written beside the active zone (e.g. `active zone`).
    #[serde(default)]
    pub active_zone_label: Option<String>,
}

const BACKGROUND: [u8; 3] = [255, 255, 255];
const MEMBRANE: [u8; 3] = [120, 120, 120];
const ACTIVE_ZONE: [u8; 3] = [25, 25, 25];

/// Renders `scene` as a `width_px` × `width_px` PNG at `path` (written atomically).
pub fn render_snapshot(
    path: &Path,
    scene: &SnapshotData,
    width_px: u32,
) -> Result<(), OutputError> {
    if !(32..=8192).contains(&width_px) {
        return Err(OutputError::new(
            path,
            format!("snapshot width {width_px} px is outside 32..=8192"),
        ));
    }
    validate(path, scene)?;
    ensure_fonts().map_err(|e| OutputError::new(path, e))?;
    let w = width_px as usize;
    let mut img = Canvas {
        w,
        px: vec![0; w * w * 3],
    };
    for p in img.px.chunks_mut(3) {
        p.copy_from_slice(&BACKGROUND);
    }
    let view = View::fit(scene, w);

    if let Some((c, r)) = scene.membrane {
        let (cx, cy) = view.to_px(c);
        img.ring(
            cx,
            cy,
            r * view.scale,
            (w as f64 / 400.0).max(1.5),
            MEMBRANE,
        );
    }
    if let (Some((m, r)), Some((az, a))) = (scene.membrane, scene.active_zone) {
        draw_cap(&mut img, &view, m, r, az, a);
    }

    let mut order: Vec<&SnapParticle> = scene.particles.iter().filter(|p| p.present).collect();
    // Farthest (largest y) first so nearer spheres cover them; ties keep input order
    // (stable sort), so the image is a pure function of the data.
    order.sort_by(|a, b| b.pos[1].total_cmp(&a.pos[1]));
    for p in order {
        let (cx, cy) = view.to_px(p.pos);
        let shade = view.depth_factor(p.pos[1]);
        img.sphere(cx, cy, p.radius * view.scale, p.color, shade);
    }

    let time = scene
        .caption
        .clone()
        .unwrap_or_else(|| format!("t = {}", time_text(scene.time)));
    let text = if scene.label.is_empty() {
        time
    } else {
        format!("{}   {time}", scene.label)
    };
    let size = (width_px as f64 / 32.0).max(12.0);
    let small = (width_px as f64 / 42.0).max(10.0);
    // Legend swatches and the scale bar are pixels; their words are text, drawn below.
    let mut words: Vec<(String, (i32, i32), f64)> = Vec::new();
    for (k, (name, color)) in scene.legend.iter().enumerate() {
        let y = w as f64 - small * (1.6 * (scene.legend.len() - k) as f64);
        let x = small * 1.2;
        img.sphere(x, y, 0.45 * small, *color, 1.0);
        words.push((
            name.clone(),
            ((x + small) as i32, (y - 0.6 * small) as i32),
            small,
        ));
    }
    if let Some((len, label)) = &scene.scale_bar {
        let px = len * view.scale;
        if px.is_finite() && px > 0.0 && px < 0.8 * w as f64 {
            let (x1, y) = (w as f64 - small * 1.2, w as f64 - small * 1.4);
            let x0 = x1 - px;
            let thick = (w as f64 / 200.0).max(2.0);
            let mut x = x0;
            while x <= x1 {
                img.disc(x, y, 0.5 * thick, [0, 0, 0]);
                x += 0.5 * thick;
            }
            for xe in [x0, x1] {
                for dy in [-1.0, 1.0] {
                    img.disc(xe, y + dy * thick, 0.5 * thick, [0, 0, 0]);
                }
            }
            words.push((label.clone(), (x0 as i32, (y - 1.6 * small) as i32), small));
        }
    }
    if let (Some(label), Some((m, r)), Some((az, _))) =
        (&scene.active_zone_label, scene.membrane, scene.active_zone)
    {
        // Beside the cap, just outside the membrane on the zone's side of the picture.
        let d = [az[0] - m[0], az[1] - m[1], az[2] - m[2]];
        let len = (d[0] * d[0] + d[2] * d[2]).sqrt().max(1e-300);
        let out = [
            m[0] + d[0] / len * 1.04 * r,
            m[1],
            m[2] + d[2] / len * 1.04 * r,
        ];
        let (x, y) = view.to_px(out);
        let below = y > view.half_px;
        let ty = if below {
            y - 0.2 * small
        } else {
            y - 0.8 * small
        };
        words.push((
            label.clone(),
            ((x + 0.3 * w as f64 / 10.0) as i32, ty as i32),
            small,
        ));
    }
    {
        let root =
            BitMapBackend::with_buffer(&mut img.px, (width_px, width_px)).into_drawing_area();
        root.draw_text(
            &text,
            &(FAMILY, size).into_font().color(&BLACK),
            ((size * 0.6) as i32, (size * 0.5) as i32),
        )
        .map_err(|e| OutputError::new(path, format!("drawing snapshot text: {e}")))?;
        for (t, at, sz) in &words {
            root.draw_text(t, &(FAMILY, *sz).into_font().color(&BLACK), *at)
                .map_err(|e| OutputError::new(path, format!("drawing snapshot text: {e}")))?;
        }
        root.present()
            .map_err(|e| OutputError::new(path, format!("drawing snapshot text: {e}")))?;
    }
    let png = encode_png(width_px, width_px, &img.px).map_err(|e| OutputError::new(path, e))?;
    write_atomic_bytes(path, &png)
}

fn validate(path: &Path, scene: &SnapshotData) -> Result<(), OutputError> {
    for (i, p) in scene.particles.iter().enumerate() {
        if p.present
            && (p.pos.iter().any(|v| !v.is_finite()) || !(p.radius.is_finite() && p.radius >= 0.0))
        {
            return Err(OutputError::new(
                path,
                format!(
                    "snapshot particle {i}: position {:?} and radius {} must be finite, radius >= 0",
                    p.pos, p.radius
                ),
            ));
        }
    }
    if let Some((c, r)) = scene.membrane {
        if c.iter().any(|v| !v.is_finite()) || !(r.is_finite() && r > 0.0) {
            return Err(OutputError::new(
                path,
                format!("snapshot membrane centre {c:?} radius {r}: need finite, radius > 0"),
            ));
        }
    }
    if let Some((c, a)) = scene.active_zone {
        if c.iter().any(|v| !v.is_finite()) || !(a.is_finite() && a > 0.0) {
            return Err(OutputError::new(
                path,
                format!("snapshot active zone centre {c:?} radius {a}: need finite, radius > 0"),
            ));
        }
    }
    if !scene.time.is_finite() {
        return Err(OutputError::new(path, "snapshot time is not finite"));
    }
    Ok(())
}

/// World-to-pixel mapping of the x–z projection and the depth range along y.
struct View {
    center: [f64; 3],
    scale: f64,
    half_px: f64,
    y_near: f64,
    y_far: f64,
}

impl View {
    fn fit(scene: &SnapshotData, w: usize) -> Self {
        let (center, half, y_near, y_far) = match scene.membrane {
            // Room for the membrane line and the active zone just outside it.
            Some((c, r)) => (c, 1.08 * r, c[1] - r, c[1] + r),
            None => {
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for p in scene.particles.iter().filter(|p| p.present) {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p.pos[k] - p.radius);
                        hi[k] = hi[k].max(p.pos[k] + p.radius);
                    }
                }
                if lo[0] > hi[0] {
                    ([0.0; 3], 1.0, -1.0, 1.0)
                } else {
                    let c = [
                        0.5 * (lo[0] + hi[0]),
                        0.5 * (lo[1] + hi[1]),
                        0.5 * (lo[2] + hi[2]),
                    ];
                    let half = 0.55 * (hi[0] - lo[0]).max(hi[2] - lo[2]);
                    let half = if half > 0.0 { half } else { 1.0 };
                    (c, half, lo[1], hi[1])
                }
            }
        };
        let half_px = w as f64 / 2.0;
        Self {
            center,
            scale: half_px / half,
            half_px,
            y_near,
            y_far,
        }
    }

    /// Pixel coordinates (x right, row down) of a world point; z points up on the page.
    fn to_px(&self, p: [f64; 3]) -> (f64, f64) {
        (
            self.half_px + (p[0] - self.center[0]) * self.scale,
            self.half_px - (p[2] - self.center[2]) * self.scale,
        )
    }

    /// Brightness factor: 1 at the near side, 0.6 at the far side, so depth reads at a
    /// glance in a flat projection.
    fn depth_factor(&self, y: f64) -> f64 {
        let span = self.y_far - self.y_near;
        let f = if span > 0.0 {
            (y - self.y_near) / span
        } else {
            0.5
        };
        1.0 - 0.4 * f.clamp(0.0, 1.0)
    }
}

/// The active zone: the spherical cap around `az` (projected onto the membrane sphere)
/// with rim radius `a`, painted as many small discs along its surface, so it shows as a
/// thick arc when seen edge-on and as a patch when it faces the viewer.
fn draw_cap(img: &mut Canvas, view: &View, m: [f64; 3], r: f64, az: [f64; 3], a: f64) {
    let d = [az[0] - m[0], az[1] - m[1], az[2] - m[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    // A centre at the sphere's middle has no direction: put the zone at the bottom.
    let n = if len > 0.0 {
        [d[0] / len, d[1] / len, d[2] / len]
    } else {
        [0.0, 0.0, -1.0]
    };
    // Any two unit vectors orthogonal to n span the cap's tangent plane.
    let helper = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let u = normalize(cross(n, helper));
    let v = cross(n, u);
    let theta_max = (a / r).clamp(0.0, 1.0).asin();
    let thick = (img.w as f64 / 110.0).max(3.0);
    let r_px = r * view.scale;
    let rings = ((r_px * theta_max / (0.4 * thick)).ceil() as usize).clamp(1, 400);
    let spokes = ((2.0 * std::f64::consts::PI * r_px * theta_max / (0.4 * thick)).ceil() as usize)
        .clamp(8, 2000);
    // Drawn a little outside the membrane line so the membrane stays visible next to it.
    let rr = r + 0.5 * thick / view.scale;
    for i in 0..=rings {
        let th = theta_max * i as f64 / rings as f64;
        let (s, c) = th.sin_cos();
        let k = if i == 0 { 1 } else { spokes };
        for j in 0..k {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / k as f64;
            let (sp, cp) = ph.sin_cos();
            let p = [0, 1, 2].map(|q| m[q] + rr * (c * n[q] + s * (cp * u[q] + sp * v[q])));
            let (x, y) = view.to_px(p);
            img.disc(x, y, 0.5 * thick, ACTIVE_ZONE);
        }
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / l, a[1] / l, a[2] / l]
}

/// A square RGB8 image with anti-aliased primitives.
struct Canvas {
    w: usize,
    px: Vec<u8>,
}

impl Canvas {
    /// Blends `color` into pixel (x, y) with weight `alpha` in [0, 1]; off-image is ignored.
    fn blend(&mut self, x: i64, y: i64, color: [f64; 3], alpha: f64) {
        if x < 0 || y < 0 || x >= self.w as i64 || y >= self.w as i64 || alpha <= 0.0 {
            return;
        }
        let i = (y as usize * self.w + x as usize) * 3;
        let a = alpha.min(1.0);
        for (dst, c) in self.px[i..i + 3].iter_mut().zip(color) {
            let old = *dst as f64;
            *dst = (old + (c - old) * a).round().clamp(0.0, 255.0) as u8;
        }
    }

    /// Pixel bounds of a box around (cx, cy) with half-size `r`, clipped to the image.
    fn bounds(&self, cx: f64, cy: f64, r: f64) -> (i64, i64, i64, i64) {
        let max = self.w as i64 - 1;
        (
            ((cx - r).floor() as i64).clamp(0, max),
            ((cx + r).ceil() as i64).clamp(0, max),
            ((cy - r).floor() as i64).clamp(0, max),
            ((cy + r).ceil() as i64).clamp(0, max),
        )
    }

    fn disc(&mut self, cx: f64, cy: f64, r: f64, color: [u8; 3]) {
        let c = color.map(f64::from);
        let (x0, x1, y0, y1) = self.bounds(cx, cy, r + 1.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
                self.blend(x, y, c, r + 0.5 - d);
            }
        }
    }

    fn ring(&mut self, cx: f64, cy: f64, r: f64, width: f64, color: [u8; 3]) {
        let c = color.map(f64::from);
        let (x0, x1, y0, y1) = self.bounds(cx, cy, r + width + 1.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
                self.blend(x, y, c, 0.5 * width + 0.5 - (d - r).abs());
            }
        }
    }

    /// A shaded sphere of pixel radius `r`: Lambert light from the upper left and front,
    /// a small highlight, a darker rim as outline, everything scaled by `shade` (depth).
    fn sphere(&mut self, cx: f64, cy: f64, r: f64, color: [u8; 3], shade: f64) {
        // Sub-pixel particles still show as a dot rather than vanishing.
        let r = r.max(0.8);
        let base = color.map(f64::from);
        // Thin on small spheres (synapsin) so their colour still shows, capped on big ones.
        let rim = (0.14 * r).clamp(0.7, 3.0);
        let light = normalize([-0.35, 0.45, 0.82]);
        let (x0, x1, y0, y1) = self.bounds(cx, cy, r + 1.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let dx = x as f64 + 0.5 - cx;
                let dy = cy - (y as f64 + 0.5);
                let d = (dx * dx + dy * dy).sqrt();
                let cover = r + 0.5 - d;
                if cover <= 0.0 {
                    continue;
                }
                let col = if d > r - rim {
                    base.map(|b| b * 0.5 * shade)
                } else {
                    let (nx, ny) = (dx / r, dy / r);
                    let nz = (1.0 - nx * nx - ny * ny).max(0.0).sqrt();
                    let lambert = (nx * light[0] + ny * light[1] + nz * light[2]).max(0.0);
                    let spec = lambert.powi(24) * 0.45;
                    base.map(|b| {
                        let lit = b * (0.5 + 0.5 * lambert) * shade;
                        lit + (255.0 - lit) * spec * shade
                    })
                };
                self.blend(x, y, col, cover);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::testutil::{decode_png, keep, scratch_dir};

    const BLUE: [u8; 3] = [40, 90, 230];
    const RED: [u8; 3] = [220, 30, 30];

    fn pixel(px: &[u8], w: u32, x: f64, y: f64) -> [u8; 3] {
        let i = ((y as usize) * w as usize + x as usize) * 3;
        [px[i], px[i + 1], px[i + 2]]
    }

    fn is_blue(p: [u8; 3]) -> bool {
        p[2] as i32 > p[0] as i32 + 60 && p[2] > p[1]
    }

    fn is_red(p: [u8; 3]) -> bool {
        p[0] as i32 > p[2] as i32 + 60 && p[0] > p[1]
    }

    /// A pseudo-cluster like Figure 13: vesicles near the bottom (active zone), synapsin
    /// between them, a few free vesicles and a removed one.
    fn cluster_scene() -> SnapshotData {
        let mut particles = Vec::new();
        let mut s: u64 = 12345;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 1_000_000) as f64 / 1_000_000.0
        };
        // Uniform points in a ball of radius `r` around `c` (rejection sampling).
        let mut in_ball = |c: [f64; 3], r: f64| loop {
            let p = [2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0];
            if p.iter().map(|v| v * v).sum::<f64>() <= 1.0 {
                break [c[0] + r * p[0], c[1] + r * p[1], c[2] + r * p[2]];
            }
        };
        let cluster = [0.0, 0.0, -330.0];
        for _ in 0..110 {
            let pos = in_ball(cluster, 150.0);
            particles.push(SnapParticle {
                pos,
                radius: 20.0,
                color: BLUE,
                present: true,
            });
        }
        for _ in 0..330 {
            let pos = in_ball(cluster, 175.0);
            particles.push(SnapParticle {
                pos,
                radius: 5.0,
                color: RED,
                present: true,
            });
        }
        for k in 0..24 {
            let pos = in_ball([0.0, 0.0, 120.0], 300.0);
            particles.push(SnapParticle {
                pos,
                radius: 20.0,
                color: BLUE,
                present: k != 3,
            });
        }
        SnapshotData {
            particles,
            membrane: Some(([0.0; 3], 500.0)),
            active_zone: Some(([0.0, 0.0, -500.0], 113.0)),
            time: 600.0,
            label: "Figure 14a".into(),
            ..Default::default()
        }
    }

    #[test]
    fn snapshot_shows_particles_membrane_and_active_zone() {
        let dir = scratch_dir("snap");
        let path = dir.join("snap.png");
        let scene = SnapshotData {
            particles: vec![
                SnapParticle {
                    pos: [-200.0, 0.0, 100.0],
                    radius: 30.0,
                    color: BLUE,
                    present: true,
                },
                SnapParticle {
                    pos: [200.0, 0.0, 100.0],
                    radius: 30.0,
                    color: RED,
                    present: true,
                },
                // Removed: must not be drawn.
                SnapParticle {
                    pos: [0.0, 0.0, 300.0],
                    radius: 30.0,
                    color: BLUE,
                    present: false,
                },
            ],
            membrane: Some(([0.0; 3], 500.0)),
            active_zone: Some(([0.0, 0.0, -500.0], 120.0)),
            time: 620.0,
            label: String::new(),
            ..Default::default()
        };
        render_snapshot(&path, &scene, 400).unwrap();
        let (w, h, px) = decode_png(&path);
        assert_eq!((w, h), (400, 400));
        // scale: 200 px per 1.08 * 500 world units.
        let s = 200.0 / 540.0;
        let at = |x: f64, z: f64| pixel(&px, w, 200.0 + x * s, 200.0 - z * s);
        assert!(is_blue(at(-200.0, 100.0)), "{:?}", at(-200.0, 100.0));
        assert!(is_red(at(200.0, 100.0)), "{:?}", at(200.0, 100.0));
        assert_eq!(at(0.0, 300.0), BACKGROUND, "removed particle drawn");
        assert_eq!(at(0.0, 0.0), BACKGROUND);
        // Membrane on the left and right edges of the circle: grey.
        let m = at(-500.0, 0.0);
        assert!(m[0] < 200 && m[0] == m[1] && m[1] == m[2], "membrane {m:?}");
        // Active zone at the bottom: near black, thick.
        let az = pixel(&px, w, 200.0, 200.0 + 500.0 * s + 2.0);
        assert!(az.iter().all(|&c| c < 80), "active zone {az:?}");
        // Not at the top of the membrane.
        let top = pixel(&px, w, 200.0, 200.0 - 500.0 * s - 2.0);
        assert!(top.iter().all(|&c| c > 80), "top {top:?}");
        // Outline of a sphere is darker than its middle.
        let edge = at(-200.0 - 29.0, 100.0);
        let mid = at(-200.0, 100.0);
        assert!(edge[2] < mid[2], "edge {edge:?} mid {mid:?}");
    }

    #[test]
    fn nearer_particles_cover_farther_ones_and_are_brighter() {
        let dir = scratch_dir("snap-depth");
        let near = SnapParticle {
            pos: [0.0, -300.0, 0.0],
            radius: 40.0,
            color: BLUE,
            present: true,
        };
        let far = SnapParticle {
            pos: [0.0, 300.0, 0.0],
            radius: 40.0,
            color: RED,
            present: true,
        };
        for (k, parts) in [vec![near, far], vec![far, near]].into_iter().enumerate() {
            let path = dir.join(format!("d{k}.png"));
            let scene = SnapshotData {
                particles: parts,
                membrane: Some(([0.0; 3], 500.0)),
                ..Default::default()
            };
            render_snapshot(&path, &scene, 200).unwrap();
            let (w, _, px) = decode_png(&path);
            assert!(
                is_blue(pixel(&px, w, 100.0, 100.0)),
                "order {k}: far particle on top"
            );
        }
        // Same colour, same size: the far one is darker.
        let path = dir.join("shade.png");
        let mut far_blue = far;
        far_blue.color = BLUE;
        far_blue.pos[0] = 250.0;
        let scene = SnapshotData {
            particles: vec![near, far_blue],
            membrane: Some(([0.0; 3], 500.0)),
            ..Default::default()
        };
        render_snapshot(&path, &scene, 200).unwrap();
        let (w, _, px) = decode_png(&path);
        let s = 100.0 / 540.0;
        let a = pixel(&px, w, 100.0, 100.0);
        let b = pixel(&px, w, 100.0 + 250.0 * s, 100.0);
        assert!(a[2] > b[2] + 30, "near {a:?} far {b:?}");
    }

    #[test]
    fn cluster_snapshot_for_eyes() {
        let dir = scratch_dir("snap-cluster");
        let path = dir.join("figure14a.png");
        let scene = cluster_scene();
        render_snapshot(&path, &scene, 700).unwrap();
        let (w, h, px) = decode_png(&path);
        assert_eq!((w, h), (700, 700));
        let blue = px.chunks(3).filter(|p| is_blue([p[0], p[1], p[2]])).count();
        let red = px.chunks(3).filter(|p| is_red([p[0], p[1], p[2]])).count();
        assert!(blue > 5000 && red > 1000, "blue {blue} red {red}");
        // Text drawn in the top-left corner (dark glyph pixels on white background).
        let dark_in_corner = (5..40)
            .flat_map(|y| (5..300).map(move |x| (x, y)))
            .filter(|&(x, y)| pixel(&px, w, x as f64, y as f64).iter().all(|&c| c < 100))
            .count();
        assert!(dark_in_corner > 50, "no text: {dark_in_corner}");
        keep(&path);
    }

    #[test]
    fn view_fits_particles_without_membrane() {
        let dir = scratch_dir("snap-fit");
        let path = dir.join("fit.png");
        let scene = SnapshotData {
            particles: vec![
                SnapParticle {
                    pos: [1e6, 0.0, 1e6],
                    radius: 1.0,
                    color: RED,
                    present: true,
                },
                SnapParticle {
                    pos: [1e6 + 10.0, 0.0, 1e6],
                    radius: 1.0,
                    color: BLUE,
                    present: true,
                },
            ],
            ..Default::default()
        };
        render_snapshot(&path, &scene, 200).unwrap();
        let (w, _, px) = decode_png(&path);
        let red = px.chunks(3).filter(|p| is_red([p[0], p[1], p[2]])).count();
        let blue = px.chunks(3).filter(|p| is_blue([p[0], p[1], p[2]])).count();
        assert!(red > 20 && blue > 20, "red {red} blue {blue}");
        assert!(is_red(pixel(&px, w, 100.0 - 5.0 * 100.0 / 6.6, 100.0)));
    }

    #[test]
    fn bad_scenes_are_errors_and_write_nothing() {
        let dir = scratch_dir("snap-bad");
        let path = dir.join("bad.png");
        let mut scene = cluster_scene();
        scene.particles[4].pos[0] = f64::NAN;
        let err = render_snapshot(&path, &scene, 300).unwrap_err();
        assert!(err.reason().contains("particle 4"), "{err}");
        let err = render_snapshot(&path, &cluster_scene(), 8).unwrap_err();
        assert!(err.reason().contains("width"), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn time_text_is_readable() {
        assert_eq!(time_text(600.0), "600");
        assert_eq!(time_text(620.000_000_000_1), "620");
        assert_eq!(time_text(0.125), "0.125");
        assert_eq!(time_text(1e9), "1.0000e9");
    }
}
