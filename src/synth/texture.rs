//! Procedural surface appearance: albedo as a function of a surface point, for the kinds of surface
//! an indoor scene has, from nearly textureless paint to busy posters.

use super::rng::{Rng, hash3};
use serde::{Deserialize, Serialize};

/// A surface's appearance. Coordinates are metres on the surface (rectangles) or in the world
/// (curved primitives).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Texture {
    /// Painted wall or ceiling: one colour with very faint low-frequency variation (the hard,
    /// nearly textureless case for matching).
    Paint {
        /// Base albedo.
        colour: [f32; 3],
        /// Noise amplitude (≈ 0.01–0.04).
        amplitude: f32,
    },
    /// Wallpaper or fabric stripes.
    Stripes {
        /// First colour.
        a: [f32; 3],
        /// Second colour.
        b: [f32; 3],
        /// Stripe period, metres.
        period: f32,
    },
    /// Wooden planks with grain.
    Wood {
        /// Base albedo.
        colour: [f32; 3],
        /// Plank width, metres.
        plank: f32,
        /// Seed for per-plank variation.
        seed: u32,
    },
    /// Square tiles with grout lines.
    Tiles {
        /// Tile albedo.
        colour: [f32; 3],
        /// Grout albedo.
        grout: [f32; 3],
        /// Tile size, metres.
        size: f32,
    },
    /// Carpet / cardboard / fabric: high-frequency noise around a colour.
    Grain {
        /// Base albedo.
        colour: [f32; 3],
        /// Noise amplitude.
        amplitude: f32,
        /// Feature size, metres.
        scale: f32,
        /// Seed.
        seed: u32,
    },
    /// Poster / picture: coloured blobs at several scales.
    Poster {
        /// Seed.
        seed: u32,
    },
    /// Screen: dark glass with a few lit rectangles.
    Screen {
        /// Seed.
        seed: u32,
    },
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

/// Smooth value noise in [0, 1) at (x, y) with unit lattice spacing.
pub fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (xf, yf) = (x.floor(), y.floor());
    let (ix, iy) = (xf as i64 as u64, yf as i64 as u64);
    let (tx, ty) = (smooth(x - xf), smooth(y - yf));
    let s = u64::from(seed);
    let h = |dx: u64, dy: u64| hash3(ix.wrapping_add(dx), iy.wrapping_add(dy), s);
    lerp(lerp(h(0, 0), h(1, 0), tx), lerp(h(0, 1), h(1, 1), tx), ty)
}

/// Fractal value noise (4 octaves) in about [0, 1).
pub fn fbm(x: f32, y: f32, seed: u32) -> f32 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut f = 1.0;
    for o in 0..4 {
        sum += amp * value_noise(x * f, y * f, seed.wrapping_add(o * 101));
        amp *= 0.5;
        f *= 2.03;
    }
    sum / 0.9375
}

fn scale(c: [f32; 3], k: f32) -> [f32; 3] {
    [c[0] * k, c[1] * k, c[2] * k]
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        lerp(a[0], b[0], t),
        lerp(a[1], b[1], t),
        lerp(a[2], b[2], t),
    ]
}

impl Texture {
    /// Albedo (linear, 0–1) at surface coordinates (u, v) in metres.
    pub fn albedo(&self, u: f32, v: f32) -> [f32; 3] {
        match *self {
            Texture::Paint { colour, amplitude } => {
                let n = fbm(u * 1.5, v * 1.5, 7) - 0.5;
                scale(colour, 1.0 + amplitude * 2.0 * n)
            }
            Texture::Stripes { a, b, period } => {
                let t = (u / period).rem_euclid(1.0);
                let edge = smooth(((t - 0.5).abs() * 2.0 - 0.4).clamp(0.0, 0.2) / 0.2);
                let n = 1.0 + 0.06 * (fbm(u * 8.0, v * 8.0, 3) - 0.5);
                scale(mix(a, b, edge), n)
            }
            Texture::Wood {
                colour,
                plank,
                seed,
            } => {
                let row = (v / plank).floor();
                let offset = hash3(row as i64 as u64, 11, u64::from(seed)) * 3.0;
                let tone = 0.8 + 0.35 * hash3(row as i64 as u64, 5, u64::from(seed));
                let grain = fbm((u + offset) * 1.2, (v / plank).fract() * 6.0, seed);
                let rings = (0.5 + 0.5 * ((u + offset) * 14.0 + grain * 9.0).sin()) * 0.25;
                let seam = if (v / plank).fract() < 0.03 {
                    0.55
                } else {
                    1.0
                };
                scale(colour, tone * (0.85 + rings) * seam)
            }
            Texture::Tiles {
                colour,
                grout,
                size,
            } => {
                let (fu, fv) = ((u / size).rem_euclid(1.0), (v / size).rem_euclid(1.0));
                let g = 0.04;
                if fu < g || fv < g {
                    grout
                } else {
                    let cell = hash3(
                        (u / size).floor() as i64 as u64,
                        (v / size).floor() as i64 as u64,
                        9,
                    );
                    scale(
                        colour,
                        0.9 + 0.2 * cell + 0.08 * (fbm(u * 20.0, v * 20.0, 4) - 0.5),
                    )
                }
            }
            Texture::Grain {
                colour,
                amplitude,
                scale: s,
                seed,
            } => {
                let n = fbm(u / s, v / s, seed) - 0.5;
                let fine = value_noise(u / (s * 0.25), v / (s * 0.25), seed ^ 0x55) - 0.5;
                scale(colour, 1.0 + amplitude * (1.6 * n + 0.8 * fine))
            }
            Texture::Poster { seed } => {
                let mut rng = Rng::new(u64::from(seed));
                let base = rng.colour(0.2, 0.9);
                let mut c = base;
                for k in 0..6 {
                    let col = rng.colour(0.05, 1.0);
                    let (cx, cy, r) = (
                        rng.range(0.0, 0.8) as f32,
                        rng.range(0.0, 0.8) as f32,
                        rng.range(0.05, 0.3) as f32,
                    );
                    let d = ((u - cx).powi(2) + (v - cy).powi(2)).sqrt();
                    let wobble = 0.03 * (fbm(u * 10.0, v * 10.0, seed + k) - 0.5);
                    if d + wobble < r {
                        c = col;
                    }
                }
                let stripes = (0.5 + 0.5 * (u * 40.0).sin()) * 0.15;
                scale(c, 0.9 + stripes)
            }
            Texture::Screen { seed } => {
                let mut rng = Rng::new(u64::from(seed));
                let mut c = [0.03, 0.03, 0.04];
                for _ in 0..5 {
                    let (x0, y0) = (rng.range(0.0, 0.4) as f32, rng.range(0.0, 0.25) as f32);
                    let (w, h) = (rng.range(0.05, 0.2) as f32, rng.range(0.02, 0.1) as f32);
                    let col = rng.colour(0.3, 0.95);
                    if u > x0 && u < x0 + w && v > y0 && v < y0 + h {
                        c = col;
                    }
                }
                c
            }
        }
    }
}
