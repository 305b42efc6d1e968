//! Binary masks for the vision tracker: morphological opening and closing with a square
//! structuring element, and 8-connected components.
//!
//! They give exactly what `imageproc::morphology::{open_mut, close_mut}` (`Norm::LInf`) and
//! `imageproc::region_labelling::connected_components` (`Connectivity::Eight`) give — the same
//! pixels, and components numbered in the raster order of their first pixel — without a
//! distance transform or a label image per call, 64 pixels to a machine word: the tracker
//! runs them on a few windows of every frame.

/// A `width × height` binary image, row by row, 64 pixels to a word (bit `i` of word `j` of a
/// row is pixel `64 j + i`; bits past `width` are 0): the morphology works on whole words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Mask {
    width: usize,
    height: usize,
    /// Words per row.
    stride: usize,
    bits: Vec<u64>,
}

impl Mask {
    /// A mask of `width × height` with pixel (x, y) set where `set(x, y)`.
    pub fn from_fn(width: usize, height: usize, mut set: impl FnMut(usize, usize) -> bool) -> Self {
        let stride = width.div_ceil(64);
        let mut bits = vec![0u64; stride * height];
        for y in 0..height {
            let row = &mut bits[y * stride..(y + 1) * stride];
            for x in 0..width {
                if set(x, y) {
                    row[x / 64] |= 1 << (x % 64);
                }
            }
        }
        Self {
            width,
            height,
            stride,
            bits,
        }
    }

    /// Whether pixel (x, y) is set.
    pub fn get(&self, x: usize, y: usize) -> bool {
        self.bits[y * self.stride + x / 64] >> (x % 64) & 1 == 1
    }

    /// The bits of the last word of a row that are pixels.
    fn last_word_mask(&self) -> u64 {
        match self.width % 64 {
            0 => u64::MAX,
            r => (1u64 << r) - 1,
        }
    }

    /// Number of set pixels.
    fn count(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Opening (erosion, then dilation) with the square of half-side `k`.
    pub fn open(&mut self, k: u8) {
        self.morph(k, false);
        self.morph(k, true);
    }

    /// Closing (dilation, then erosion) with the square of half-side `k`.
    pub fn close(&mut self, k: u8) {
        self.morph(k, true);
        self.morph(k, false);
    }

    /// Dilation (`grow`: set within Chebyshev distance `k` of a set pixel) or erosion (keep the
    /// pixels farther than `k` from every unset one; outside the image counts as neither).
    fn morph(&mut self, k: u8, grow: bool) {
        let (w, h, stride) = (self.width, self.height, self.stride);
        if w == 0 || h == 0 {
            return;
        }
        let last = self.last_word_mask();
        // Without a pixel to measure from, imageproc's distance is its cap, min(w + h, 255):
        // everything is set (dilation) or unset (erosion) when that cap is within k.
        let set = self.count();
        if (grow && set == 0) || (!grow && set == w * h) {
            let capped = (w + h).min(255) <= usize::from(k);
            let fill = if grow { capped } else { !capped };
            for row in self.bits.chunks_exact_mut(stride) {
                row.fill(if fill { u64::MAX } else { 0 });
                row[stride - 1] &= last;
            }
            return;
        }
        let k = usize::from(k);
        // Separable: along rows (k one-pixel steps, words shifted with the neighbours' carry
        // bits), then along columns; true where any (grow) or all (erode) pixels of the window,
        // clipped to the image, are set. Clipping is the same as counting the outside as unset
        // (grow) or set (erode).
        let outside = if grow { 0 } else { u64::MAX };
        let mut row = vec![0u64; stride];
        let mut rows = vec![0u64; stride * h];
        for y in 0..h {
            row.copy_from_slice(&self.bits[y * stride..(y + 1) * stride]);
            row[stride - 1] |= outside & !last;
            for _ in 0..k {
                let mut carry_in = outside >> 63;
                for j in 0..stride {
                    let word = row[j];
                    let from_left = (word << 1) | carry_in;
                    let next = if j + 1 < stride { row[j + 1] } else { outside };
                    let from_right = (word >> 1) | (next << 63);
                    carry_in = word >> 63;
                    row[j] = if grow {
                        word | from_left | from_right
                    } else {
                        word & from_left & from_right
                    };
                }
                // Padding bits stay what the outside is.
                row[stride - 1] = (row[stride - 1] & last) | (outside & !last);
            }
            row[stride - 1] &= last;
            rows[y * stride..(y + 1) * stride].copy_from_slice(&row);
        }
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(k), (y + k + 1).min(h));
            let out = &mut self.bits[y * stride..(y + 1) * stride];
            out.copy_from_slice(&rows[y0 * stride..(y0 + 1) * stride]);
            for yy in y0 + 1..y1 {
                let src = &rows[yy * stride..(yy + 1) * stride];
                for (o, s) in out.iter_mut().zip(src) {
                    *o = if grow { *o | s } else { *o & s };
                }
            }
        }
    }

    /// 8-connected components of the set pixels, numbered in the raster order of their first
    /// pixel: per pixel, its component (0, 1, …) or `None`; and the number of components.
    pub fn components(&self) -> (Vec<Option<u32>>, usize) {
        let (w, h) = (self.width, self.height);
        let mut provisional = vec![0u32; w * h];
        // Union–find over provisional labels (1-based; 0 unused).
        let mut parent: Vec<u32> = vec![0];
        fn root(parent: &mut [u32], mut a: u32) -> u32 {
            while parent[a as usize] != a {
                let up = parent[parent[a as usize] as usize];
                parent[a as usize] = up;
                a = up;
            }
            a
        }
        for y in 0..h {
            for x in 0..w {
                if !self.get(x, y) {
                    continue;
                }
                let mut neighbours = [0u32; 4];
                let mut n = 0;
                let mut look = |xx: usize, yy: usize| {
                    let l = provisional[yy * w + xx];
                    if l != 0 {
                        neighbours[n] = l;
                        n += 1;
                    }
                };
                if x > 0 {
                    look(x - 1, y);
                }
                if y > 0 {
                    look(x, y - 1);
                    if x > 0 {
                        look(x - 1, y - 1);
                    }
                    if x + 1 < w {
                        look(x + 1, y - 1);
                    }
                }
                let label = match neighbours[..n].iter().min() {
                    None => {
                        let l = parent.len() as u32;
                        parent.push(l);
                        l
                    }
                    Some(&m) => {
                        for &l in &neighbours[..n] {
                            let (a, b) = (root(&mut parent, m), root(&mut parent, l));
                            if a != b {
                                parent[a.max(b) as usize] = a.min(b);
                            }
                        }
                        m
                    }
                };
                provisional[y * w + x] = label;
            }
        }
        // Final numbers in the raster order of each component's first pixel.
        let mut number = vec![u32::MAX; parent.len()];
        let mut count = 0u32;
        let labels = provisional
            .iter()
            .map(|&l| {
                (l != 0).then(|| {
                    let r = root(&mut parent, l) as usize;
                    if number[r] == u32::MAX {
                        number[r] = count;
                        count += 1;
                    }
                    number[r]
                })
            })
            .collect();
        (labels, count as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma};
    use imageproc::distance_transform::Norm;
    use imageproc::morphology::{close_mut, open_mut};
    use imageproc::region_labelling::{connected_components, Connectivity};
    use rand::{Rng, SeedableRng};

    fn gray(m: &Mask) -> GrayImage {
        GrayImage::from_fn(m.width as u32, m.height as u32, |x, y| {
            Luma([if m.get(x as usize, y as usize) {
                255
            } else {
                0
            }])
        })
    }

    #[test]
    fn masks_open_close_and_label_as_imageproc_does() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for case in 0..300 {
            let (w, h) = (rng.random_range(1..24), rng.random_range(1..24));
            let density = rng.random_range(0.0..1.0);
            let k = [0u8, 1, 1, 2, 3, 40][case % 6];
            let m = Mask::from_fn(w, h, |_, _| rng.random_bool(density));
            for closing in [false, true] {
                let mut ours = m.clone();
                let mut theirs = gray(&m);
                if closing {
                    ours.close(k);
                    close_mut(&mut theirs, Norm::LInf, k);
                } else {
                    ours.open(k);
                    open_mut(&mut theirs, Norm::LInf, k);
                }
                assert_eq!(gray(&ours), theirs, "case {case}, {w}×{h}, k {k}");
            }
            let (labels, count) = m.components();
            let theirs = connected_components(&gray(&m), Connectivity::Eight, Luma([0u8]));
            let want: Vec<Option<u32>> = theirs.pixels().map(|p| p[0].checked_sub(1)).collect();
            assert_eq!(labels, want, "case {case}");
            assert_eq!(
                count as u32,
                theirs.pixels().map(|p| p[0]).max().unwrap_or(0)
            );
        }
    }
}
