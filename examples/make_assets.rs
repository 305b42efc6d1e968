//! Writes the renderer's textures into `assets/` (run `cargo run --example make_assets`).
//!
//! `floor_tiles.png`: 4 × 4 pool tiles with grout, one texture period (0.5 m of floor, tiles of
//! 0.125 m). Deterministic: the output is committed and regenerating it gives the same bytes.

use std::path::Path;

use shoal::math::{splitmix64_mix, GOLDEN_GAMMA};

/// Texture size, px (a power of two, for the mip chain).
const SIZE_PX: u32 = 256;
/// Tiles per texture side.
const TILES: u32 = 4;
/// Grout line width, px.
const GROUT_PX: f64 = 3.0;

/// A small integer hash (splitmix64's finaliser) mapped to 0…1.
fn hash01(a: u64, b: u64) -> f64 {
    let z = splitmix64_mix(
        a.wrapping_mul(GOLDEN_GAMMA)
            .wrapping_add(b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)),
    );
    (z >> 11) as f64 / (1u64 << 53) as f64
}

fn main() {
    let tile_px = SIZE_PX / TILES;
    let img = image::RgbImage::from_fn(SIZE_PX, SIZE_PX, |x, y| {
        let (tx, ty) = (x / tile_px, y / tile_px);
        let (fx, fy) = ((x % tile_px) as f64 + 0.5, (y % tile_px) as f64 + 0.5);
        // Distance to the nearest tile edge: the grout half-width sits on each side.
        let edge = fx.min(fy).min(tile_px as f64 - fx).min(tile_px as f64 - fy);
        let grain = hash01(u64::from(x) * 7919 + 1, u64::from(y)) - 0.5;
        if edge < GROUT_PX / 2.0 {
            let g = (178.0 + 10.0 * grain).round() as u8;
            return image::Rgb([g, g.saturating_add(4), g.saturating_add(4)]);
        }
        // Glazed tiles: pale aqua, each a slightly different shade, with a faint glaze grain
        // and a bevel darkening next to the grout.
        let shade = hash01(u64::from(tx), u64::from(ty) + 101) - 0.5;
        let bevel = ((edge - GROUT_PX / 2.0) / 3.0).min(1.0);
        let k = (0.90 + 0.10 * bevel) * (1.0 + 0.06 * shade + 0.02 * grain);
        let px = |c: f64| (c * k).round().clamp(0.0, 255.0) as u8;
        image::Rgb([px(200.0), px(228.0), px(236.0)])
    });
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/floor_tiles.png");
    if let Err(e) = img.save(&out) {
        eprintln!("cannot write {}: {e}", out.display());
        std::process::exit(1);
    }
    println!("wrote {}", out.display());
}
