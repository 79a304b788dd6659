//! Graph-based image over-segmentation (Felzenszwalb & Huttenlocher 2004) at working resolution:
//! the candidate regions that plane instances are built from.

use crate::raster::Raster;

/// Disjoint-set forest with the per-component internal difference of the algorithm.
struct Forest {
    parent: Vec<u32>,
    size: Vec<u32>,
    internal: Vec<f32>,
}

impl Forest {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
            size: vec![1; n],
            internal: vec![0.0; n],
        }
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[x as usize];
            self.parent[x as usize] = self.parent[p as usize];
            x = p;
        }
        x
    }

    fn union(&mut self, a: u32, b: u32, w: f32) {
        let (a, b) = if self.size[a as usize] >= self.size[b as usize] {
            (a, b)
        } else {
            (b, a)
        };
        self.parent[b as usize] = a;
        self.size[a as usize] += self.size[b as usize];
        self.internal[a as usize] = w;
    }
}

/// Sorts edges by weight, stably (edges of equal weight keep their order), as
/// `sort_by(total_cmp)` would for these weights: colour distances are non-negative and finite, so
/// their bit patterns order as they do. An LSD radix sort over the bits of the ~77 000 edges of a
/// 160×120 grid took detection from 4.09 to 3.26 ms (criterion, 2-core VM), where the comparison
/// sort had been 43 % of it; three passes of 11 bits, their histograms counted in one sweep,
/// instead of four of 8: detection 3.93–4.11 → 3.44–3.70 ms (four interleaved criterion pairs).
fn sort_by_weight(edges: &mut Vec<(f32, u32, u32)>) {
    const BITS: u32 = 11;
    const PASSES: usize = u32::BITS.div_ceil(BITS) as usize; // over the 32 bits of an f32
    const BUCKETS: usize = 1 << BITS;
    let digit = |e: &(f32, u32, u32), pass: u32| {
        ((e.0.to_bits() >> (pass * BITS)) as usize) & (BUCKETS - 1)
    };
    let mut counts = vec![[0usize; BUCKETS]; PASSES];
    for e in edges.iter() {
        for (pass, c) in counts.iter_mut().enumerate() {
            c[digit(e, pass as u32)] += 1;
        }
    }
    let mut scratch = vec![(0.0f32, 0u32, 0u32); edges.len()];
    for (pass, count) in counts.iter().enumerate() {
        if count.contains(&edges.len()) {
            continue; // every edge has this digit: the pass would not move any
        }
        let mut start = [0usize; BUCKETS];
        for d in 1..BUCKETS {
            start[d] = start[d - 1] + count[d - 1];
        }
        for e in edges.iter() {
            let d = digit(e, pass as u32);
            scratch[start[d]] = *e;
            start[d] += 1;
        }
        std::mem::swap(edges, &mut scratch);
    }
}

/// Segments an RGB image (f32 channels, `rgb[3·i + c]`, 0–255) of `width × height` into regions:
/// returns a label per pixel (0..n, dense, row-major order of first appearance) and n.
/// `k` sets the scale (larger → bigger regions); regions smaller than `min_size` pixels are merged
/// into their most similar neighbour.
pub fn segment(
    rgb: &[f32],
    width: u32,
    height: u32,
    k: f32,
    min_size: u32,
) -> (Raster<u32>, usize) {
    let (w, h) = (width as usize, height as usize);
    let n = w * h;
    let diff = |a: usize, b: usize| {
        let (x, y) = (&rgb[3 * a..3 * a + 3], &rgb[3 * b..3 * b + 3]);
        ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt()
    };
    let mut edges: Vec<(f32, u32, u32)> = Vec::with_capacity(4 * n);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if x + 1 < w {
                edges.push((diff(i, i + 1), i as u32, (i + 1) as u32));
            }
            if y + 1 < h {
                edges.push((diff(i, i + w), i as u32, (i + w) as u32));
            }
            if x + 1 < w && y + 1 < h {
                edges.push((diff(i, i + w + 1), i as u32, (i + w + 1) as u32));
            }
            if x > 0 && y + 1 < h {
                edges.push((diff(i, i + w - 1), i as u32, (i + w - 1) as u32));
            }
        }
    }
    sort_by_weight(&mut edges);
    let mut f = Forest::new(n);
    for &(wgt, a, b) in &edges {
        let (ra, rb) = (f.find(a), f.find(b));
        if ra == rb {
            continue;
        }
        let ta = f.internal[ra as usize] + k / f.size[ra as usize] as f32;
        let tb = f.internal[rb as usize] + k / f.size[rb as usize] as f32;
        if wgt <= ta.min(tb) {
            f.union(ra, rb, wgt);
        }
    }
    for &(_, a, b) in &edges {
        let (ra, rb) = (f.find(a), f.find(b));
        if ra != rb && (f.size[ra as usize] < min_size || f.size[rb as usize] < min_size) {
            f.union(ra, rb, 0.0);
        }
    }
    let mut dense = vec![u32::MAX; n];
    let mut labels = vec![0u32; n];
    let mut count = 0usize;
    for (i, l) in labels.iter_mut().enumerate() {
        let r = f.find(i as u32) as usize;
        if dense[r] == u32::MAX {
            dense[r] = count as u32;
            count += 1;
        }
        *l = dense[r];
    }
    let raster = Raster::from_vec(width, height, labels)
        .unwrap_or_else(|_| Raster::filled(width, height, 0));
    (raster, count)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_sort_by_weight_as_a_stable_comparison_sort_does() {
        // Weights with ties (quantised), zeros, and values spanning every radix digit.
        let mut state = 12345u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            state
        };
        let mut edges: Vec<(f32, u32, u32)> = (0..5000u32)
            .map(|i| {
                let r = next();
                let w = match r % 4 {
                    0 => 0.0,
                    1 => (r % 16) as f32,
                    2 => (r >> 8) as f32 / 1000.0,
                    _ => 441.67 * (r % 1000) as f32 / 999.0,
                };
                (w, i, r)
            })
            .collect();
        let mut expected = edges.clone();
        expected.sort_by(|a, b| a.0.total_cmp(&b.0));
        sort_by_weight(&mut edges);
        assert_eq!(edges, expected);
        // All equal: order kept.
        let mut same: Vec<(f32, u32, u32)> = (0..10).map(|i| (3.5, i, i)).collect();
        let before = same.clone();
        sort_by_weight(&mut same);
        assert_eq!(same, before);
    }

    #[test]
    fn two_flat_halves_become_two_regions() {
        let (w, h) = (20u32, 10u32);
        let rgb: Vec<f32> = (0..w * h)
            .flat_map(|i| {
                if i % w < 10 {
                    [200.0, 10.0, 10.0]
                } else {
                    [10.0, 10.0, 200.0]
                }
            })
            .collect();
        let (labels, n) = segment(&rgb, w, h, 300.0, 5);
        assert_eq!(n, 2);
        assert_ne!(labels.get(0, 0), labels.get(19, 9));
        assert_eq!(labels.get(0, 0), labels.get(9, 9));
    }
}
