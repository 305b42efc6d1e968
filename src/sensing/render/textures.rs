//! Textures and render targets: the floor tiles (decoded from `assets/` with their mip chain),
//! the seeded caustic cells, and per image size the colour and depth targets and the readback
//! buffer the frame comes back through.

use nalgebra::Vector2;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::device::ErrorSink;
use super::noise::FrameNoise;
use super::RenderError;

/// The camera image: 8-bit sRGB values, encoded by the shader.
pub(super) const OUTPUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
pub(super) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The static layer: linear light (half floats are plenty: 11 bits of mantissa, a tenth of an
/// 8-bit step) and what the pixel shows (camera.wgsl's `fs_bake`).
pub(super) const LAYER_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// The lens map: each output pixel's undistorted normalised coordinates (camera.wgsl's
/// `fs_lens_map`).
pub(super) const LENS_MAP_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg32Float;

/// The lens map camera.wgsl's `fs_lens_map` draws, computed on the CPU in the same f32
/// arithmetic (for adapters that cannot render `LENS_MAP_FORMAT`, GL): per pixel, row-major,
/// the undistorted normalised coordinates (x, y) of its centre, by ten fixed-point steps
/// x_u = x_d / (1 + k1 r² + k2 r⁴).
pub(super) fn lens_map_texels(
    width: u32,
    height: u32,
    focal_px: f32,
    principal_px: [f32; 2],
    k1: f32,
    k2: f32,
) -> Vec<f32> {
    let mut out = Vec::with_capacity(2 * width as usize * height as usize);
    for y in 0..height {
        for x in 0..width {
            let xd = [
                (x as f32 + 0.5 - principal_px[0]) / focal_px,
                (y as f32 + 0.5 - principal_px[1]) / focal_px,
            ];
            let mut xu = xd;
            for _ in 0..10 {
                let r2 = xu[0] * xu[0] + xu[1] * xu[1];
                let s = 1.0 + k1 * r2 + k2 * r2 * r2;
                xu = [xd[0] / s, xd[1] / s];
            }
            out.extend_from_slice(&xu);
        }
    }
    out
}
const FLOOR_TILES_PNG: &[u8] = include_bytes!("../../../assets/floor_tiles.png");
/// Size of the caustic cell texture, texels per side.
const CAUSTIC_TEXELS: usize = 512;
/// Cells per side of the caustic texture (camera.wgsl's CAUSTIC_CELLS).
const CAUSTIC_CELLS: usize = 8;

fn srgb_to_linear(c: u8) -> f64 {
    let c = f64::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

pub(super) fn linear_rgb(rgb: [u8; 3]) -> [f64; 3] {
    rgb.map(srgb_to_linear)
}

/// The floor tile texture, uploaded with its mips (see [`tile_mips`]).
pub(super) fn floor_tiles(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
) -> Result<wgpu::TextureView, RenderError> {
    Ok(upload_texture(
        device,
        queue,
        "floor tiles",
        wgpu::TextureFormat::Rgba8Unorm,
        &tile_mips()?,
    ))
}

/// The caustic cell texture (see [`caustic_cells`]), its feature points drawn from `rng`.
pub(super) fn caustic_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    rng: &mut ChaCha8Rng,
) -> wgpu::TextureView {
    upload_texture(
        device,
        queue,
        "caustic cells",
        wgpu::TextureFormat::R8Unorm,
        &[(CAUSTIC_TEXELS as u32, caustic_cells(rng))],
    )
}

/// Decodes the tile texture into linear light (RGBA8, plenty for these pale colours, and no
/// sRGB decoding per sample on a software rasterizer) with its mip chain (2×2 box filter).
fn tile_mips() -> Result<Vec<(u32, Vec<u8>)>, RenderError> {
    let img = image::load_from_memory_with_format(FLOOR_TILES_PNG, image::ImageFormat::Png)
        .map_err(|e| RenderError::Asset(format!("floor_tiles.png: {e}")))?
        .to_rgba8();
    let size = img.width();
    if size != img.height() || !size.is_power_of_two() {
        return Err(RenderError::Asset(
            "floor_tiles.png must be square, a power of two".into(),
        ));
    }
    let mut linear: Vec<f32> = img
        .into_raw()
        .chunks_exact(4)
        .flat_map(|px| {
            let l = |c: u8| srgb_to_linear(c) as f32;
            [l(px[0]), l(px[1]), l(px[2]), f32::from(px[3]) / 255.0]
        })
        .collect();
    let quantise = |v: &[f32]| {
        v.iter()
            .map(|&c| (c * 255.0).round().clamp(0.0, 255.0) as u8)
            .collect()
    };
    let mut levels = vec![(size, quantise(&linear))];
    let mut s = size as usize;
    while s > 1 {
        let half = s / 2;
        let mut next = vec![0f32; half * half * 4];
        for y in 0..half {
            for x in 0..half {
                for c in 0..4 {
                    let at = |xx: usize, yy: usize| linear[(yy * s + xx) * 4 + c];
                    next[(y * half + x) * 4 + c] = 0.25
                        * (at(2 * x, 2 * y)
                            + at(2 * x + 1, 2 * y)
                            + at(2 * x, 2 * y + 1)
                            + at(2 * x + 1, 2 * y + 1));
                }
            }
        }
        levels.push((half as u32, quantise(&next)));
        (linear, s) = (next, half);
    }
    Ok(levels)
}

/// A tileable cellular pattern for the caustics: per texel, the distance to the nearest cell
/// edge (in cells, ×2, clamped), of `CAUSTIC_CELLS`² cells with seeded feature points.
fn caustic_cells(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let n = CAUSTIC_CELLS;
    let points: Vec<Vector2<f64>> = (0..n * n)
        .map(|_| Vector2::new(rng.random_range(0.1..0.9), rng.random_range(0.1..0.9)))
        .collect();
    let texels_per_cell = (CAUSTIC_TEXELS / n) as f64;
    let mut out = vec![0u8; CAUSTIC_TEXELS * CAUSTIC_TEXELS];
    for (i, texel) in out.iter_mut().enumerate() {
        let q = Vector2::new(
            ((i % CAUSTIC_TEXELS) as f64 + 0.5) / texels_per_cell,
            ((i / CAUSTIC_TEXELS) as f64 + 0.5) / texels_per_cell,
        );
        let (cx, cy) = (q.x.floor() as i64, q.y.floor() as i64);
        // The nearest two feature points among the 5×5 cells around (wrapping: tileable).
        let (mut p1, mut d1, mut p2, mut d2) = (q, f64::MAX, q, f64::MAX);
        for dy in -2..=2 {
            for dx in -2..=2 {
                let (x, y) = (cx + dx, cy + dy);
                let k = (y.rem_euclid(n as i64) as usize) * n + x.rem_euclid(n as i64) as usize;
                let p = Vector2::new(x as f64, y as f64) + points[k];
                let d = (p - q).norm_squared();
                if d < d1 {
                    (p2, d2, p1, d1) = (p1, d1, p, d);
                } else if d < d2 {
                    (p2, d2) = (p, d);
                }
            }
        }
        // Distance from q to the bisector of its two nearest points: the cell edge.
        let edge = (d2 - d1) / (2.0 * (p2 - p1).norm().max(1e-9));
        *texel = (edge * 2.0 * 255.0).round().clamp(0.0, 255.0) as u8;
    }
    out
}

/// Uploads a square texture with its mips (`(size, texels)` per level); returns its view.
fn upload_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    format: wgpu::TextureFormat,
    mips: &[(u32, Vec<u8>)],
) -> wgpu::TextureView {
    let bytes_per_texel = format.block_copy_size(None).unwrap_or(4);
    let tile_size = mips.first().map_or(1, |m| m.0);
    let tiles = device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: tile_size,
            height: tile_size,
            depth_or_array_layers: 1,
        },
        mip_level_count: mips.len() as u32,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (level, (size, data)) in mips.iter().enumerate() {
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &tiles,
                mip_level: level as u32,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(bytes_per_texel * size),
                rows_per_image: Some(*size),
            },
            wgpu::Extent3d {
                width: *size,
                height: *size,
                depth_or_array_layers: 1,
            },
        );
    }
    tiles.create_view(&wgpu::TextureViewDescriptor::default())
}

/// Render targets and readback for one image size.
pub(super) struct Targets {
    width: u32,
    height: u32,
    /// The static layer, its depth and the bind group the frame's draws read it through.
    pub layer_view: wgpu::TextureView,
    pub layer_depth_view: wgpu::TextureView,
    pub layer_bind_group: wgpu::BindGroup,
    /// The image every frame starts from, drawn once per pose: the static layer finished (a
    /// pinhole lens) or its linear light (lens distortion).
    finished: (wgpu::Texture, wgpu::TextureView),
    pub depth_view: wgpu::TextureView,
    output: wgpu::Texture,
    pub output_view: wgpu::TextureView,
    /// With lens distortion: the linear-light scene, the lens map and the post pass's bind
    /// group.
    pub linear: Option<LensTargets>,
    readback: wgpu::Buffer,
    padded_row_bytes: u32,
}

/// With lens distortion: the frame's linear-light scene, the lens map (drawn once per pose)
/// and the lens pass's bind group (both).
pub(super) struct LensTargets {
    texture: wgpu::Texture,
    /// The lens map's texture (written by the CPU where the adapter cannot render it).
    pub map: wgpu::Texture,
    pub view: wgpu::TextureView,
    pub map_view: wgpu::TextureView,
    pub bind_group: wgpu::BindGroup,
}

/// What the lens pass samples the linear-light scene with: its format, the post pass's bind
/// group layout and sampler.
pub(super) struct LensInput<'a> {
    pub format: wgpu::TextureFormat,
    /// Whether a pipeline draws the lens map (else the CPU writes it).
    pub map_drawn: bool,
    pub layout: &'a wgpu::BindGroupLayout,
    pub sampler: &'a wgpu::Sampler,
}

impl Targets {
    /// Targets for a `width × height` image, the static layer bound through `layer_layout`;
    /// with `lens`, also the linear-light scene texture and its bind group for the lens pass.
    pub fn new(
        device: &wgpu::Device,
        width: u32,
        height: u32,
        layer_layout: &wgpu::BindGroupLayout,
        lens: Option<LensInput<'_>>,
    ) -> Self {
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        use wgpu::TextureUsages as U;
        let depth = texture("scene depth", DEPTH_FORMAT, U::RENDER_ATTACHMENT);
        let layer_view = texture(
            "static layer",
            LAYER_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING,
        )
        .create_view(&Default::default());
        let layer_depth_view = texture(
            "static layer depth",
            DEPTH_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING,
        )
        .create_view(&Default::default());
        let layer_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("static layer"),
            layout: layer_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&layer_view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&layer_depth_view),
                },
            ],
        });
        let finished = {
            let format = lens.as_ref().map_or(OUTPUT_FORMAT, |l| l.format);
            let t = texture(
                "static layer finished",
                format,
                U::RENDER_ATTACHMENT | U::COPY_SRC,
            );
            let view = t.create_view(&Default::default());
            (t, view)
        };
        let output = texture(
            "camera image",
            OUTPUT_FORMAT,
            U::RENDER_ATTACHMENT | U::COPY_SRC | U::COPY_DST,
        );
        let linear = lens.map(|lens| {
            let linear = texture(
                "linear scene",
                lens.format,
                U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_DST,
            );
            let view = linear.create_view(&Default::default());
            let map = texture(
                "lens map",
                LENS_MAP_FORMAT,
                if lens.map_drawn {
                    U::RENDER_ATTACHMENT | U::TEXTURE_BINDING
                } else {
                    U::TEXTURE_BINDING | U::COPY_DST
                },
            );
            let map_view = map.create_view(&Default::default());
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("linear scene"),
                layout: lens.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(lens.sampler),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::TextureView(&map_view),
                    },
                ],
            });
            LensTargets {
                texture: linear,
                map,
                view,
                map_view,
                bind_group,
            }
        });
        // Texture → buffer copies need rows padded to 256 bytes.
        let padded_row_bytes = (4 * width).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row_bytes) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self {
            width,
            height,
            layer_view,
            layer_depth_view,
            layer_bind_group,
            finished,
            depth_view: depth.create_view(&Default::default()),
            output_view: output.create_view(&Default::default()),
            output,
            linear,
            readback,
            padded_row_bytes,
        }
    }

    /// True when these targets are for a `width × height` image.
    pub fn fit(&self, width: u32, height: u32) -> bool {
        self.width == width && self.height == height
    }

    /// The view the static layer is finished into (its linear light, with lens distortion).
    pub fn finished_view(&self) -> &wgpu::TextureView {
        &self.finished.1
    }

    /// Encodes the copy every frame starts from: the static layer's finished image into the
    /// camera image (with lens distortion: its linear light into the linear scene).
    pub fn encode_start(&self, encoder: &mut wgpu::CommandEncoder) {
        let whole = |texture| wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        };
        let size = wgpu::Extent3d {
            width: self.width,
            height: self.height,
            depth_or_array_layers: 1,
        };
        let to = self.linear.as_ref().map_or(&self.output, |l| &l.texture);
        encoder.copy_texture_to_texture(whole(&self.finished.0), whole(to), size);
    }

    /// Encodes the copy of the camera image into the readback buffer.
    pub fn encode_readback(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.output,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row_bytes),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Waits for the submitted frame and reads the camera image back (RGB of the RGBA texels,
    /// plus `noise`; `errors` is checked once the device is idle).
    pub fn read_image(
        &self,
        device: &wgpu::Device,
        errors: &ErrorSink,
        noise: Option<FrameNoise<'_>>,
    ) -> Result<image::RgbImage, RenderError> {
        let (width, height) = (self.width, self.height);
        let (sender, receiver) = std::sync::mpsc::channel();
        self.readback.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = sender.send(r);
        });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Gpu(format!("waiting for the frame: {e}")))?;
        errors.take()?;
        receiver
            .recv()
            .map_err(|_| RenderError::Gpu("readback never completed".into()))?
            .map_err(|e| RenderError::Gpu(format!("mapping the readback buffer: {e}")))?;
        let image = {
            let view = self
                .readback
                .get_mapped_range(..)
                .map_err(|e| RenderError::Gpu(format!("reading the readback buffer: {e}")))?;
            let row = self.padded_row_bytes as usize;
            let mut rgb = vec![0u8; width as usize * height as usize * 3];
            for (y, (dst, src)) in rgb
                .chunks_exact_mut(width as usize * 3)
                .zip(view.chunks_exact(row))
                .enumerate()
            {
                rgb_from_rgba(src, dst);
                if let Some(noise) = &noise {
                    noise.add_to_row(y as u32, dst);
                }
            }
            image::RgbImage::from_raw(width, height, rgb)
        };
        self.readback.unmap();
        image.ok_or_else(|| RenderError::Gpu("readback has the wrong size".into()))
    }
}

/// Drops the alpha of the RGBA8 pixels of `rgba` into the RGB8 pixels of `rgb` (as many as
/// `rgb` holds), four pixels (three 32-bit words) at a time.
fn rgb_from_rgba(rgba: &[u8], rgb: &mut [u8]) {
    for (d, s) in rgb.chunks_exact_mut(12).zip(rgba.chunks_exact(16)) {
        let px =
            |i: usize| u32::from_le_bytes([s[4 * i], s[4 * i + 1], s[4 * i + 2], s[4 * i + 3]]);
        let (p0, p1, p2, p3) = (px(0), px(1), px(2), px(3));
        let words = [
            (p0 & 0x00ff_ffff) | (p1 << 24),
            ((p1 >> 8) & 0xffff) | (p2 << 16),
            ((p2 >> 16) & 0xff) | (p3 << 8),
        ];
        for (k, w) in words.iter().enumerate() {
            d[4 * k..4 * k + 4].copy_from_slice(&w.to_le_bytes());
        }
    }
    let pixels = rgb.len() / 3;
    for i in pixels / 4 * 4..pixels {
        rgb[3 * i..3 * i + 3].copy_from_slice(&rgba[4 * i..4 * i + 3]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb_from_rgba_drops_alpha_whatever_the_width() {
        for width in [1usize, 3, 4, 5, 8, 13] {
            let rgba: Vec<u8> = (0..4 * width).map(|i| i as u8).collect();
            // A padded row: extra bytes after the pixels are not pixels.
            let padded: Vec<u8> = rgba.iter().copied().chain([0xaa; 7]).collect();
            let mut rgb = vec![0u8; 3 * width];
            rgb_from_rgba(&padded, &mut rgb);
            let want: Vec<u8> = rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
            assert_eq!(rgb, want, "width {width}");
        }
    }

    #[test]
    fn tile_mips_reach_one_texel() {
        let mips = tile_mips().unwrap();
        assert_eq!(mips.last().unwrap().0, 1);
        for (s, data) in &mips {
            assert_eq!(data.len(), (*s * *s * 4) as usize);
        }
    }
}
