//! CPU ray casting of a [`Scene`] with a bounding-volume hierarchy, Lambertian shading and sensor
//! noise; produces colour, depth, plane-instance and semantic maps with exact geometry.
//!
//! Geometry is intersected in `f64` relative to the camera centre, so the depth of a pixel on a face
//! equals the plane-depth formula `−1/(pᵀK⁻¹x̃)` for that face's plane to ~1e-12 relative.

use super::rng::gauss3;
use super::scene::{Face, Primitive, Scene};
use super::texture::Texture;
use crate::geometry::{Intrinsics, Pose};
use crate::raster::Raster;
use glam::DVec3;
use image::RgbImage;
use rayon::prelude::*;

/// Rows per rayon task: 8 rows of 640 px is ~5k rays, well above the spawn overhead.
const ROWS_PER_TASK: usize = 8;
/// Entries of the display-gamma table (12 bits: finer than the 8-bit output after noise).
const GAMMA_STEPS: usize = 4096;
/// BVH leaves hold at most this many shapes.
const LEAF_SIZE: usize = 2;

#[derive(Debug, Clone, Copy)]
struct Aabb {
    min: DVec3,
    max: DVec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };

    fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    fn centre(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }

    /// Entry distance of a ray (origin o, inverse direction inv) if it hits before `t_max`.
    fn hit(&self, o: DVec3, inv: DVec3, t_max: f64) -> Option<f64> {
        let t0 = (self.min - o) * inv;
        let t1 = (self.max - o) * inv;
        let tmin = t0.min(t1).max_element().max(0.0);
        let tmax = t0.max(t1).min_element().min(t_max);
        (tmin <= tmax).then_some(tmin)
    }
}

#[derive(Debug, Clone, Copy)]
enum Shape {
    Face(usize),
    Primitive(usize),
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: first shape index and count; inner: left child index (right = left + 1), count 0.
    first: usize,
    count: usize,
}

/// A scene prepared for ray casting.
#[derive(Debug, Clone)]
pub struct Renderer {
    scene: Scene,
    shapes: Vec<Shape>,
    nodes: Vec<Node>,
}

/// What a camera sees in one frame.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// Colour with shading and sensor noise.
    pub rgb: RgbImage,
    /// Depth along the optical axis, metres (0 where nothing was hit).
    pub depth: Raster<f32>,
    /// Plane id per pixel (0 = not a GT plane: clutter, ceiling, nothing).
    pub instances: Raster<u16>,
    /// Class id per pixel (0 = none).
    pub semantics: Raster<u8>,
}

/// Per-render options.
#[derive(Debug, Clone, Copy)]
pub struct RenderOptions {
    /// Standard deviation of additive Gaussian sensor noise, 8-bit levels. By default 2.0.
    pub noise_sigma: f32,
    /// Seed of the per-pixel noise (combined with the frame index).
    pub noise_seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            noise_sigma: 2.0,
            noise_seed: 0,
        }
    }
}

struct Hit {
    t: f64,
    shape: Shape,
    point: DVec3,
    normal: DVec3,
}

fn shape_bounds(scene: &Scene, s: Shape) -> Aabb {
    match s {
        Shape::Face(i) => {
            let c = scene.faces[i].rect.corners();
            let eps = DVec3::splat(1e-6);
            let mut b = Aabb::EMPTY;
            for p in c {
                b = b.union(Aabb {
                    min: p - eps,
                    max: p + eps,
                });
            }
            b
        }
        Shape::Primitive(i) => match scene.primitives[i] {
            Primitive::Sphere { centre, radius, .. } => Aabb {
                min: centre - DVec3::splat(radius),
                max: centre + DVec3::splat(radius),
            },
            Primitive::Cylinder {
                base,
                radius,
                height,
                ..
            } => Aabb {
                min: base - DVec3::new(radius, radius, 0.0),
                max: base + DVec3::new(radius, radius, height),
            },
        },
    }
}

impl Renderer {
    /// Builds the BVH of a scene.
    pub fn new(scene: Scene) -> Self {
        let mut shapes: Vec<Shape> = (0..scene.faces.len()).map(Shape::Face).collect();
        shapes.extend((0..scene.primitives.len()).map(Shape::Primitive));
        let bounds: Vec<Aabb> = shapes.iter().map(|s| shape_bounds(&scene, *s)).collect();
        let mut items: Vec<(Shape, Aabb)> = shapes.into_iter().zip(bounds).collect();
        let mut nodes = vec![Node {
            bounds: Aabb::EMPTY,
            first: 0,
            count: 0,
        }];
        build(&mut nodes, 0, &mut items, 0);
        Self {
            scene,
            shapes: items.into_iter().map(|(s, _)| s).collect(),
            nodes,
        }
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    fn intersect_shape(&self, s: Shape, o: DVec3, d: DVec3, t_max: f64) -> Option<Hit> {
        match s {
            Shape::Face(i) => {
                let r = &self.scene.faces[i].rect;
                let n = r.normal();
                let denom = n.dot(d);
                if denom.abs() < 1e-12 {
                    return None;
                }
                let t = n.dot(r.corner - o) / denom;
                if !(t > 1e-6 && t < t_max) {
                    return None;
                }
                let p = o + d * t;
                let rel = p - r.corner;
                let (a, b) = (rel.dot(r.u), rel.dot(r.v));
                (a >= 0.0 && a <= r.width && b >= 0.0 && b <= r.height).then_some(Hit {
                    t,
                    shape: s,
                    point: p,
                    normal: n,
                })
            }
            Shape::Primitive(i) => match self.scene.primitives[i] {
                Primitive::Sphere { centre, radius, .. } => {
                    let oc = o - centre;
                    let bq = oc.dot(d);
                    let c = oc.length_squared() - radius * radius;
                    let a = d.length_squared();
                    let disc = bq * bq - a * c;
                    if disc < 0.0 {
                        return None;
                    }
                    let sq = disc.sqrt();
                    let t = [(-bq - sq) / a, (-bq + sq) / a]
                        .into_iter()
                        .find(|t| *t > 1e-6 && *t < t_max)?;
                    let p = o + d * t;
                    Some(Hit {
                        t,
                        shape: s,
                        point: p,
                        normal: (p - centre) / radius,
                    })
                }
                Primitive::Cylinder {
                    base,
                    radius,
                    height,
                    ..
                } => {
                    let mut best: Option<Hit> = None;
                    // Side: (ox + t dx)² + (oy + t dy)² = r² in the cylinder's xy frame.
                    let (ox, oy) = (o.x - base.x, o.y - base.y);
                    let a = d.x * d.x + d.y * d.y;
                    if a > 1e-14 {
                        let bq = ox * d.x + oy * d.y;
                        let c = ox * ox + oy * oy - radius * radius;
                        let disc = bq * bq - a * c;
                        if disc >= 0.0 {
                            let sq = disc.sqrt();
                            for t in [(-bq - sq) / a, (-bq + sq) / a] {
                                let z = o.z + t * d.z - base.z;
                                if t > 1e-6 && t < t_max && (0.0..=height).contains(&z) {
                                    let p = o + d * t;
                                    let n = DVec3::new(p.x - base.x, p.y - base.y, 0.0) / radius;
                                    best = Some(Hit {
                                        t,
                                        shape: s,
                                        point: p,
                                        normal: n,
                                    });
                                    break;
                                }
                            }
                        }
                    }
                    // Top cap.
                    if d.z.abs() > 1e-12 {
                        let t = (base.z + height - o.z) / d.z;
                        let limit = best.as_ref().map_or(t_max, |h| h.t);
                        if t > 1e-6 && t < limit {
                            let p = o + d * t;
                            if (p.x - base.x).powi(2) + (p.y - base.y).powi(2) <= radius * radius {
                                best = Some(Hit {
                                    t,
                                    shape: s,
                                    point: p,
                                    normal: DVec3::Z,
                                });
                            }
                        }
                    }
                    best
                }
            },
        }
    }

    fn cast(&self, o: DVec3, d: DVec3) -> Option<Hit> {
        let inv = d.recip();
        let mut best: Option<Hit> = None;
        // (node, entry distance); children are pushed far first so the near one is popped first and
        // shrinks t_max before the far one is looked at.
        let mut stack = [(0usize, 0.0f64); 64];
        let mut top = 0;
        if self.nodes[0].bounds.hit(o, inv, f64::INFINITY).is_some() {
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (index, entry) = stack[top];
            let t_max = best.as_ref().map_or(f64::INFINITY, |h| h.t);
            if entry > t_max {
                continue;
            }
            let node = self.nodes[index];
            if node.count > 0 {
                for &s in &self.shapes[node.first..node.first + node.count] {
                    let t_max = best.as_ref().map_or(f64::INFINITY, |h| h.t);
                    if let Some(h) = self.intersect_shape(s, o, d, t_max) {
                        best = Some(h);
                    }
                }
                continue;
            }
            let (l, r) = (node.first, node.first + 1);
            let hl = self.nodes[l].bounds.hit(o, inv, t_max);
            let hr = self.nodes[r].bounds.hit(o, inv, t_max);
            let mut push = |n: usize, t: f64| {
                if top < stack.len() {
                    stack[top] = (n, t);
                    top += 1;
                }
            };
            match (hl, hr) {
                (Some(a), Some(b)) if a <= b => {
                    push(r, b);
                    push(l, a);
                }
                (Some(a), Some(b)) => {
                    push(l, a);
                    push(r, b);
                }
                (Some(a), None) => push(l, a),
                (None, Some(b)) => push(r, b),
                (None, None) => {}
            }
        }
        best
    }

    fn albedo(&self, hit: &Hit) -> [f32; 3] {
        let texture: Texture;
        let (u, v) = match hit.shape {
            Shape::Face(i) => {
                let f: &Face = &self.scene.faces[i];
                texture = f.texture;
                let rel = hit.point - f.rect.corner;
                (rel.dot(f.rect.u) as f32, rel.dot(f.rect.v) as f32)
            }
            Shape::Primitive(i) => {
                texture = match self.scene.primitives[i] {
                    Primitive::Sphere { texture, .. } | Primitive::Cylinder { texture, .. } => {
                        texture
                    }
                };
                let p = hit.point;
                // Curved surfaces: wrap world coordinates so texture follows the surface.
                ((p.x + p.y) as f32, p.z as f32)
            }
        };
        texture.albedo(u, v)
    }

    fn shade(&self, hit: &Hit, view: DVec3) -> [f32; 3] {
        let albedo = self.albedo(hit);
        let n = if hit.normal.dot(view) > 0.0 {
            -hit.normal
        } else {
            hit.normal
        };
        let mut light = self.scene.ambient;
        for l in &self.scene.lights {
            let to = l.position - hit.point;
            let dist2 = to.length_squared();
            let cos = n.dot(to) / dist2.sqrt();
            if cos > 0.0 {
                light += l.intensity * cos / (1.0 + 0.3 * dist2);
            }
        }
        let light = light as f32;
        albedo.map(|a| a * light)
    }

    /// Renders the view of a camera.
    pub fn render(
        &self,
        k: &Intrinsics,
        world_from_cam: &Pose,
        frame_index: u64,
        options: &RenderOptions,
    ) -> Rendered {
        let (w, h) = (k.width as usize, k.height as usize);
        let mut rgb = vec![0u8; w * h * 3];
        let mut depth = vec![0.0f32; w * h];
        let mut instances = vec![0u16; w * h];
        let mut semantics = vec![0u8; w * h];
        let o = world_from_cam.translation;
        let r = world_from_cam.rotation;
        let noise_key = options.noise_seed ^ frame_index.wrapping_mul(0xA24B_AED4_963E_E407);
        // Display gamma through a table: three powf per pixel were a tenth of the frame time.
        let gamma: Vec<f32> = (0..=GAMMA_STEPS)
            .map(|i| (i as f32 / GAMMA_STEPS as f32).powf(1.0 / 2.2) * 255.0)
            .collect();
        rgb.par_chunks_mut(3 * w * ROWS_PER_TASK)
            .zip(depth.par_chunks_mut(w * ROWS_PER_TASK))
            .zip(instances.par_chunks_mut(w * ROWS_PER_TASK))
            .zip(semantics.par_chunks_mut(w * ROWS_PER_TASK))
            .enumerate()
            .for_each(|(chunk, (((rgb, depth), inst), sem))| {
                for (i, d) in depth.iter_mut().enumerate() {
                    let y = chunk * ROWS_PER_TASK + i / w;
                    let x = i % w;
                    let ray_cam = k.ray(x as f64, y as f64);
                    let dir = r * ray_cam;
                    let px = (y * w + x) as u64;
                    let colour = match self.cast(o, dir) {
                        Some(hit) => {
                            // ray_cam has z = 1, so the ray parameter is the depth.
                            *d = hit.t as f32;
                            if let Shape::Face(fi) = hit.shape {
                                let f = &self.scene.faces[fi];
                                inst[i] = f.plane_id;
                                sem[i] = f.class.map_or(0, |c| c.id());
                            }
                            self.shade(&hit, dir)
                        }
                        None => [0.0; 3],
                    };
                    for c in 0..3 {
                        let tone = gamma[(colour[c].clamp(0.0, 1.0) * GAMMA_STEPS as f32) as usize];
                        let noise = options.noise_sigma * gauss3(noise_key, px, c as u64);
                        rgb[3 * i + c] = (tone + noise + 0.5).clamp(0.0, 255.0) as u8;
                    }
                }
            });
        let size_err = "buffers sized w × h";
        Rendered {
            rgb: RgbImage::from_raw(k.width, k.height, rgb).expect(size_err),
            depth: Raster::from_vec(k.width, k.height, depth).expect(size_err),
            instances: Raster::from_vec(k.width, k.height, instances).expect(size_err),
            semantics: Raster::from_vec(k.width, k.height, semantics).expect(size_err),
        }
    }
}

/// Recursive median-split BVH construction over `items[..]`, writing node `index`.
fn build(nodes: &mut Vec<Node>, index: usize, items: &mut [(Shape, Aabb)], offset: usize) {
    let bounds = items.iter().fold(Aabb::EMPTY, |b, (_, a)| b.union(*a));
    if items.len() <= LEAF_SIZE {
        nodes[index] = Node {
            bounds,
            first: offset,
            count: items.len(),
        };
        return;
    }
    let centres = items.iter().fold(Aabb::EMPTY, |b, (_, a)| {
        let c = a.centre();
        b.union(Aabb { min: c, max: c })
    });
    let extent = centres.max - centres.min;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    items.sort_by(|a, b| a.1.centre()[axis].total_cmp(&b.1.centre()[axis]));
    let mid = items.len() / 2;
    let left = nodes.len();
    nodes.push(Node {
        bounds: Aabb::EMPTY,
        first: 0,
        count: 0,
    });
    nodes.push(Node {
        bounds: Aabb::EMPTY,
        first: 0,
        count: 0,
    });
    nodes[index] = Node {
        bounds,
        first: left,
        count: 0,
    };
    let (l, r) = items.split_at_mut(mid);
    build(nodes, left, l, offset);
    build(nodes, left + 1, r, offset + mid);
}
