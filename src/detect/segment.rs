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
    edges.sort_by(|a, b| a.0.total_cmp(&b.0));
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
