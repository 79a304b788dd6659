//! Procedural indoor rooms: walls, floor and ceiling, furniture of the paper's 11 plane classes built
//! from rectangles, and non-planar clutter (spheres, cylinders, lamps).
//!
//! World frame: z up (gravity along −z), the room spans `[0, W] × [0, L] × [0, H]`. Every planar face
//! is a rectangle with its own plane id (≥ 1) and class; the ceiling has no class among the 11 and, as
//! in the reference's ScanNet ground truth, is rendered but not a GT plane (id 0). Objects hung on a
//! wall (door, window, picture) are separate rectangles a few millimetres in front of it, so they are
//! their own instances.

use super::rng::Rng;
use super::texture::Texture;
use crate::classes::PlaneClass;
use crate::dataset::GtPlane;
use glam::DVec3;

/// A rectangle `corner + a·u + b·v`, a ∈ [0, width], b ∈ [0, height], with orthonormal u, v.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// One corner, world frame, metres.
    pub corner: DVec3,
    /// First edge direction (unit).
    pub u: DVec3,
    /// Second edge direction (unit, ⟂ u).
    pub v: DVec3,
    /// Extent along u, metres.
    pub width: f64,
    /// Extent along v, metres.
    pub height: f64,
}

impl Rect {
    /// Unit normal `u × v`.
    pub fn normal(&self) -> DVec3 {
        self.u.cross(self.v)
    }

    /// The four corners, counter-clockwise around the normal.
    pub fn corners(&self) -> [DVec3; 4] {
        let (a, b) = (self.u * self.width, self.v * self.height);
        [
            self.corner,
            self.corner + a,
            self.corner + a + b,
            self.corner + b,
        ]
    }

    /// Area, m².
    pub fn area(&self) -> f64 {
        self.width * self.height
    }
}

/// A planar face of the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Face {
    /// Geometry.
    pub rect: Rect,
    /// Plane id (≥ 1), or 0 for planar surfaces that are not GT planes (the ceiling).
    pub plane_id: u16,
    /// Semantic class (None for the ceiling).
    pub class: Option<PlaneClass>,
    /// Appearance.
    pub texture: Texture,
}

/// A non-planar primitive (clutter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// A sphere.
    Sphere {
        /// Centre, metres.
        centre: DVec3,
        /// Radius, metres.
        radius: f64,
        /// Appearance.
        texture: Texture,
    },
    /// A vertical capped cylinder standing on `base`.
    Cylinder {
        /// Centre of the bottom disc.
        base: DVec3,
        /// Radius, metres.
        radius: f64,
        /// Height, metres.
        height: f64,
        /// Appearance.
        texture: Texture,
    },
}

/// A point light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Position, metres.
    pub position: DVec3,
    /// Intensity (unitless; 1 ≈ fully lit at 1 m).
    pub intensity: f64,
}

/// A 2D footprint on the floor (axis-aligned box after inflation) used to keep objects apart and the
/// camera out of furniture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Min corner (x, y).
    pub min: [f64; 2],
    /// Max corner (x, y).
    pub max: [f64; 2],
}

impl Footprint {
    fn overlaps(&self, o: &Footprint, margin: f64) -> bool {
        self.min[0] - margin < o.max[0]
            && o.min[0] - margin < self.max[0]
            && self.min[1] - margin < o.max[1]
            && o.min[1] - margin < self.max[1]
    }

    /// Whether a floor point is inside the footprint inflated by `margin`.
    pub fn contains(&self, x: f64, y: f64, margin: f64) -> bool {
        x > self.min[0] - margin
            && x < self.max[0] + margin
            && y > self.min[1] - margin
            && y < self.max[1] + margin
    }
}

/// A generated room.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Room size (W, L, H), metres.
    pub size: DVec3,
    /// Planar faces.
    pub faces: Vec<Face>,
    /// Non-planar clutter.
    pub primitives: Vec<Primitive>,
    /// Lights.
    pub lights: Vec<Light>,
    /// Ambient light level.
    pub ambient: f64,
    /// Floor footprints of furniture and clutter.
    pub footprints: Vec<Footprint>,
    /// Points the camera likes to look at (object centres, wall features).
    pub points_of_interest: Vec<DVec3>,
}

impl Scene {
    /// The GT world planes (faces with a plane id), in id order.
    pub fn gt_planes(&self) -> Vec<GtPlane> {
        let mut planes: Vec<GtPlane> = self
            .faces
            .iter()
            .filter_map(|f| {
                let class = f.class?;
                if f.plane_id == 0 {
                    return None;
                }
                let n = f.rect.normal();
                Some(GtPlane {
                    id: f.plane_id,
                    class,
                    normal: n.to_array(),
                    offset: -n.dot(f.rect.corner),
                    polygon: f.rect.corners().iter().map(|c| c.to_array()).collect(),
                })
            })
            .collect();
        planes.sort_by_key(|p| p.id);
        planes
    }
}

/// Builder keeping plane ids and footprints consistent.
struct Builder {
    rng: Rng,
    size: DVec3,
    faces: Vec<Face>,
    primitives: Vec<Primitive>,
    footprints: Vec<Footprint>,
    poi: Vec<DVec3>,
    next_id: u16,
    /// Occupied intervals along each wall (wall index, from, to) for wall-hung objects.
    wall_spans: Vec<(usize, f64, f64, f64, f64)>,
}

/// Wall index → (corner at floor, direction along the wall, inward normal, length).
fn wall_frame(size: DVec3, wall: usize) -> (DVec3, DVec3, DVec3, f64) {
    let (w, l) = (size.x, size.y);
    match wall {
        0 => (DVec3::new(0.0, 0.0, 0.0), DVec3::X, DVec3::Y, w), // y = 0
        1 => (DVec3::new(w, 0.0, 0.0), DVec3::Y, -DVec3::X, l),  // x = W
        2 => (DVec3::new(w, l, 0.0), -DVec3::X, -DVec3::Y, w),   // y = L
        _ => (DVec3::new(0.0, l, 0.0), -DVec3::Y, DVec3::X, l),  // x = 0
    }
}

impl Builder {
    fn id(&mut self) -> u16 {
        let id = self.next_id;
        self.next_id += 1;
        id
    }

    fn face(&mut self, rect: Rect, class: PlaneClass, texture: Texture) {
        let plane_id = self.id();
        self.faces.push(Face {
            rect,
            plane_id,
            class: Some(class),
            texture,
        });
    }

    fn paint(&mut self, lo: f64, hi: f64) -> Texture {
        Texture::Paint {
            colour: self.rng.colour(lo, hi),
            amplitude: self.rng.range(0.01, 0.04) as f32,
        }
    }

    fn wood(&mut self) -> Texture {
        let c = [
            self.rng.range(0.35, 0.65) as f32,
            self.rng.range(0.22, 0.42) as f32,
            self.rng.range(0.1, 0.25) as f32,
        ];
        Texture::Wood {
            colour: c,
            plank: self.rng.range(0.08, 0.22) as f32,
            seed: self.rng.next_u64() as u32,
        }
    }

    fn grain(&mut self, lo: f64, hi: f64) -> Texture {
        Texture::Grain {
            colour: self.rng.colour(lo, hi),
            amplitude: self.rng.range(0.15, 0.35) as f32,
            scale: self.rng.range(0.01, 0.05) as f32,
            seed: self.rng.next_u64() as u32,
        }
    }

    fn random_texture(&mut self) -> Texture {
        match self.rng.below(4) {
            0 => self.wood(),
            1 => self.grain(0.2, 0.8),
            2 => Texture::Stripes {
                a: self.rng.colour(0.2, 0.9),
                b: self.rng.colour(0.2, 0.9),
                period: self.rng.range(0.03, 0.15) as f32,
            },
            _ => self.paint(0.25, 0.85),
        }
    }

    /// An upright box: centre (x, y) on the floor plane, yaw, half sizes (hx, hy), height range
    /// [z0, z0 + h]. Faces listed in `skip` (0 = +a, 1 = +b, 2 = −a, 3 = −b, 4 = bottom) are left out.
    #[allow(clippy::too_many_arguments)]
    fn add_box(
        &mut self,
        centre: [f64; 2],
        yaw: f64,
        half: [f64; 2],
        z0: f64,
        h: f64,
        class: PlaneClass,
        textures: &[Texture],
        skip: &[usize],
    ) {
        let a = DVec3::new(yaw.cos(), yaw.sin(), 0.0);
        let b = DVec3::new(-yaw.sin(), yaw.cos(), 0.0);
        let c = DVec3::new(centre[0], centre[1], z0);
        let (hx, hy) = (half[0], half[1]);
        let tex = |i: usize| textures[i.min(textures.len() - 1)];
        // Sides, each with its outward normal = u × v.
        let sides = [
            (c + a * hx - b * hy, b, 2.0 * hy),  // +a side: normal b × z = +a
            (c + a * hx + b * hy, -a, 2.0 * hx), // +b side: normal −a × z = +b
            (c - a * hx + b * hy, -b, 2.0 * hy), // −a side
            (c - a * hx - b * hy, a, 2.0 * hx),  // −b side
        ];
        for (i, (corner, u, width)) in sides.into_iter().enumerate() {
            if skip.contains(&i) {
                continue;
            }
            self.face(
                Rect {
                    corner,
                    u,
                    v: DVec3::Z,
                    width,
                    height: h,
                },
                class,
                tex(1),
            );
        }
        // Top (normal +z).
        self.face(
            Rect {
                corner: c - a * hx - b * hy + DVec3::Z * h,
                u: a,
                v: b,
                width: 2.0 * hx,
                height: 2.0 * hy,
            },
            class,
            tex(0),
        );
        if !skip.contains(&4) && z0 > 0.05 {
            self.face(
                Rect {
                    corner: c - a * hx + b * hy,
                    u: a,
                    v: -b,
                    width: 2.0 * hx,
                    height: 2.0 * hy,
                },
                class,
                tex(1),
            );
        }
    }

    /// Reserves a footprint for an object of half sizes (hx, hy) rotated by yaw at (x, y); false if
    /// it collides with the room walls or another object.
    fn reserve(&mut self, centre: [f64; 2], yaw: f64, half: [f64; 2], margin: f64) -> bool {
        let (c, s) = (yaw.cos().abs(), yaw.sin().abs());
        let ex = half[0] * c + half[1] * s;
        let ey = half[0] * s + half[1] * c;
        let fp = Footprint {
            min: [centre[0] - ex, centre[1] - ey],
            max: [centre[0] + ex, centre[1] + ey],
        };
        if fp.min[0] < 0.01
            || fp.min[1] < 0.01
            || fp.max[0] > self.size.x - 0.01
            || fp.max[1] > self.size.y - 0.01
        {
            return false;
        }
        if self.footprints.iter().any(|o| o.overlaps(&fp, margin)) {
            return false;
        }
        self.footprints.push(fp);
        true
    }

    /// Picks a free interval on a wall for a hung object of `width` at heights [z0, z1].
    fn wall_slot(&mut self, width: f64, z0: f64, z1: f64) -> Option<(usize, f64)> {
        for _ in 0..30 {
            let wall = self.rng.below(4);
            let len = wall_frame(self.size, wall).3;
            if len < width + 0.4 {
                continue;
            }
            let s = self.rng.range(0.2, len - width - 0.2);
            let clash = self.wall_spans.iter().any(|&(w, a, b, za, zb)| {
                w == wall && s < b + 0.1 && a < s + width + 0.1 && z0 < zb && za < z1
            });
            if !clash {
                self.wall_spans.push((wall, s, s + width, z0, z1));
                return Some((wall, s));
            }
        }
        None
    }

    fn hang(
        &mut self,
        width: f64,
        z0: f64,
        height: f64,
        inset: f64,
        class: PlaneClass,
        texture: Texture,
    ) -> bool {
        let Some((wall, s)) = self.wall_slot(width, z0, z0 + height) else {
            return false;
        };
        let (origin, along, inward, _) = wall_frame(self.size, wall);
        let corner = origin + along * s + inward * inset + DVec3::Z * z0;
        // u along the wall, v up (the normal along × z faces the wall; rendering is two-sided).
        self.face(
            Rect {
                corner,
                u: along,
                v: DVec3::Z,
                width,
                height,
            },
            class,
            texture,
        );
        self.poi
            .push(corner + along * (width / 2.0) + DVec3::Z * (height / 2.0));
        true
    }

    /// Centre and yaw for an object of half depth `hy` backed against a random wall.
    fn against_wall(&mut self, hx: f64, hy: f64) -> Option<([f64; 2], f64)> {
        let wall = self.rng.below(4);
        let (origin, along, inward, len) = wall_frame(self.size, wall);
        if len < 2.0 * hx + 0.3 {
            return None;
        }
        let s = self.rng.range(hx + 0.1, len - hx - 0.1);
        let p = origin + along * s + inward * (hy + 0.02);
        // The object's local +b axis must point into the room: b = inward.
        let yaw = (-inward.x).atan2(inward.y);
        Some(([p.x, p.y], yaw))
    }
}

/// Generates a furnished room for `seed`.
pub fn generate(seed: u64) -> Scene {
    let mut rng = Rng::new(seed);
    let size = DVec3::new(
        rng.range(3.0, 8.0),
        rng.range(3.0, 8.0),
        rng.range(2.4, 3.2),
    );
    let mut b = Builder {
        rng,
        size,
        faces: Vec::new(),
        primitives: Vec::new(),
        footprints: Vec::new(),
        poi: Vec::new(),
        next_id: 1,
        wall_spans: Vec::new(),
    };

    // --- Room shell ---
    let floor_tex = match b.rng.below(3) {
        0 => b.wood(),
        1 => Texture::Tiles {
            colour: b.rng.colour(0.4, 0.9),
            grout: b.rng.colour(0.2, 0.5),
            size: b.rng.range(0.2, 0.6) as f32,
        },
        _ => b.grain(0.25, 0.6),
    };
    b.face(
        Rect {
            corner: DVec3::ZERO,
            u: DVec3::X,
            v: DVec3::Y,
            width: size.x,
            height: size.y,
        },
        PlaneClass::Floor,
        floor_tex,
    );
    let wall_tex = if b.rng.chance(0.7) {
        b.paint(0.55, 0.92)
    } else {
        Texture::Stripes {
            a: b.rng.colour(0.5, 0.9),
            b: b.rng.colour(0.5, 0.9),
            period: b.rng.range(0.05, 0.3) as f32,
        }
    };
    for wall in 0..4 {
        let (origin, along, _, len) = wall_frame(size, wall);
        b.face(
            Rect {
                corner: origin,
                u: along,
                v: DVec3::Z,
                width: len,
                height: size.z,
            },
            PlaneClass::Wall,
            wall_tex,
        );
    }
    let ceiling_tex = b.paint(0.8, 0.95);
    b.faces.push(Face {
        rect: Rect {
            corner: DVec3::new(0.0, size.y, size.z),
            u: DVec3::X,
            v: -DVec3::Y,
            width: size.x,
            height: size.y,
        },
        plane_id: 0,
        class: None,
        texture: ceiling_tex,
    });

    // --- Wall-hung objects ---
    let door_tex = b.wood();
    b.hang(0.9, 0.0, 2.05, 0.012, PlaneClass::Door, door_tex);
    for _ in 0..b.rng.below(3) {
        let (w, h) = (b.rng.range(0.8, 1.6), b.rng.range(0.9, 1.3));
        let z0 = b.rng.range(0.8, 1.0);
        let sky = Texture::Grain {
            colour: [0.75, 0.85, 0.95],
            amplitude: 0.25,
            scale: 0.15,
            seed: b.rng.next_u64() as u32,
        };
        b.hang(w, z0, h, 0.008, PlaneClass::Window, sky);
    }
    for _ in 0..1 + b.rng.below(4) {
        let (w, h) = (b.rng.range(0.3, 0.9), b.rng.range(0.3, 0.7));
        let z0 = b.rng.range(1.1, 1.7) - h / 2.0;
        let tex = Texture::Poster {
            seed: b.rng.next_u64() as u32,
        };
        b.hang(w, z0, h, 0.02, PlaneClass::Picture, tex);
    }

    // --- Furniture ---
    let desks = b.rng.below(3);
    for _ in 0..desks {
        let (hx, hy) = (b.rng.range(0.5, 0.8), b.rng.range(0.3, 0.4));
        let Some((c, yaw)) = b.against_wall(hx, hy) else {
            continue;
        };
        if !b.reserve(c, yaw, [hx, hy], 0.1) {
            continue;
        }
        let top = b.rng.range(0.72, 0.76);
        let tex = b.wood();
        b.add_box(
            c,
            yaw,
            [hx, hy],
            top - 0.04,
            0.04,
            PlaneClass::Table,
            &[tex],
            &[],
        );
        let (a, bb) = (
            DVec3::new(yaw.cos(), yaw.sin(), 0.0),
            DVec3::new(-yaw.sin(), yaw.cos(), 0.0),
        );
        let centre = DVec3::new(c[0], c[1], 0.0);
        for (sa, sb) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let base = centre + a * (sa * (hx - 0.05)) + bb * (sb * (hy - 0.05));
            let leg_tex = Texture::Paint {
                colour: [0.2, 0.2, 0.22],
                amplitude: 0.02,
            };
            b.primitives.push(Primitive::Cylinder {
                base,
                radius: 0.02,
                height: top - 0.04,
                texture: leg_tex,
            });
        }
        b.poi.push(centre + DVec3::Z * top);
        if b.rng.chance(0.6) {
            // Monitor on a stand, facing into the room (−b side is the wall: the screen faces +b).
            let stand = centre - bb * (hy * 0.3) + DVec3::Z * top;
            let dark = Texture::Paint {
                colour: [0.08, 0.08, 0.09],
                amplitude: 0.02,
            };
            b.primitives.push(Primitive::Cylinder {
                base: stand,
                radius: 0.025,
                height: 0.12,
                texture: dark,
            });
            let screen = Texture::Screen {
                seed: b.rng.next_u64() as u32,
            };
            let (mw, mh) = (b.rng.range(0.22, 0.32), b.rng.range(0.3, 0.4));
            let mc = stand + DVec3::Z * 0.12;
            // The monitor's front face is its +b side.
            b.add_box(
                [mc.x, mc.y],
                yaw,
                [mw, 0.02],
                mc.z,
                mh,
                PlaneClass::Monitor,
                &[dark, dark],
                &[4],
            );
            let front = b.faces.len() - 4; // faces pushed: +a, +b, −a, −b, top → +b is len − 4
            b.faces[front].texture = screen;
            b.poi.push(mc + DVec3::Z * (mh / 2.0));
        }
        if b.rng.chance(0.7) {
            let chair_c = centre + bb * (hy + 0.3);
            let jitter = b.rng.range(-0.3, 0.3);
            add_chair(
                &mut b,
                [chair_c.x, chair_c.y],
                yaw + std::f64::consts::PI + jitter,
            );
        }
    }
    for _ in 0..b.rng.below(4) {
        let (hx, hy) = (b.rng.range(0.3, 0.6), b.rng.range(0.2, 0.3));
        let Some((c, yaw)) = b.against_wall(hx, hy) else {
            continue;
        };
        if !b.reserve(c, yaw, [hx, hy], 0.05) {
            continue;
        }
        let h = b.rng.range(0.8, 1.8);
        let (t0, t1) = (b.wood(), b.random_texture());
        b.add_box(
            c,
            yaw,
            [hx, hy],
            0.0,
            h,
            PlaneClass::Cabinet,
            &[t0, t1],
            &[3],
        );
        b.poi.push(DVec3::new(c[0], c[1], h * 0.6));
    }
    if b.rng.chance(0.6) {
        let (hx, hy) = (b.rng.range(0.8, 1.0), b.rng.range(0.45, 0.8));
        if let Some((c, yaw)) = b.against_wall(hx, hy)
            && b.reserve(c, yaw, [hx, hy], 0.1)
        {
            let h = b.rng.range(0.42, 0.6);
            let fabric = b.grain(0.3, 0.8);
            b.add_box(
                c,
                yaw,
                [hx, hy],
                0.0,
                h,
                PlaneClass::BedSofa,
                &[fabric],
                &[3],
            );
            if b.rng.chance(0.5) {
                // Sofa back along the wall side.
                let bb = DVec3::new(-yaw.sin(), yaw.cos(), 0.0);
                let back = DVec3::new(c[0], c[1], 0.0) - bb * (hy - 0.1);
                b.add_box(
                    [back.x, back.y],
                    yaw,
                    [hx, 0.1],
                    h,
                    0.35,
                    PlaneClass::BedSofa,
                    &[fabric],
                    &[3, 4],
                );
            }
            b.poi.push(DVec3::new(c[0], c[1], h));
        }
    }
    for _ in 0..1 + b.rng.below(4) {
        let half = [b.rng.range(0.15, 0.3), b.rng.range(0.15, 0.3)];
        let c = [
            b.rng.range(0.5, size.x - 0.5),
            b.rng.range(0.5, size.y - 0.5),
        ];
        let yaw = b.rng.range(0.0, std::f64::consts::PI);
        if !b.reserve(c, yaw, half, 0.25) {
            continue;
        }
        let h = b.rng.range(0.25, 0.6);
        let tex = b.grain(0.35, 0.75);
        b.add_box(c, yaw, half, 0.0, h, PlaneClass::Box, &[tex], &[]);
        b.poi.push(DVec3::new(c[0], c[1], h));
    }
    for _ in 0..b.rng.below(3) {
        let c = [
            b.rng.range(0.6, size.x - 0.6),
            b.rng.range(0.6, size.y - 0.6),
        ];
        let yaw = b.rng.range(0.0, std::f64::consts::TAU);
        add_chair(&mut b, c, yaw);
    }

    // --- Non-planar clutter ---
    for _ in 0..2 + b.rng.below(4) {
        let c = [
            b.rng.range(0.4, size.x - 0.4),
            b.rng.range(0.4, size.y - 0.4),
        ];
        let tex = b.random_texture();
        match b.rng.below(3) {
            0 => {
                let r = b.rng.range(0.1, 0.3);
                if b.reserve(c, 0.0, [r, r], 0.2) {
                    b.primitives.push(Primitive::Sphere {
                        centre: DVec3::new(c[0], c[1], r),
                        radius: r,
                        texture: tex,
                    });
                    b.poi.push(DVec3::new(c[0], c[1], r));
                }
            }
            1 => {
                let r = b.rng.range(0.1, 0.2);
                if b.reserve(c, 0.0, [r, r], 0.2) {
                    let h = b.rng.range(0.3, 0.7);
                    b.primitives.push(Primitive::Cylinder {
                        base: DVec3::new(c[0], c[1], 0.0),
                        radius: r,
                        height: h,
                        texture: tex,
                    });
                }
            }
            _ => {
                if b.reserve(c, 0.0, [0.2, 0.2], 0.2) {
                    let pole = b.rng.range(1.2, 1.6);
                    let metal = Texture::Paint {
                        colour: [0.6, 0.6, 0.55],
                        amplitude: 0.02,
                    };
                    b.primitives.push(Primitive::Cylinder {
                        base: DVec3::new(c[0], c[1], 0.0),
                        radius: 0.015,
                        height: pole,
                        texture: metal,
                    });
                    let shade = b.paint(0.7, 0.95);
                    b.primitives.push(Primitive::Sphere {
                        centre: DVec3::new(c[0], c[1], pole + 0.12),
                        radius: 0.17,
                        texture: shade,
                    });
                    b.poi.push(DVec3::new(c[0], c[1], pole));
                }
            }
        }
    }

    // --- Lights ---
    let mut lights = Vec::new();
    for _ in 0..1 + b.rng.below(3) {
        lights.push(Light {
            position: DVec3::new(
                b.rng.range(0.5, size.x - 0.5),
                b.rng.range(0.5, size.y - 0.5),
                size.z - 0.2,
            ),
            intensity: b.rng.range(1.2, 2.6),
        });
    }
    let ambient = b.rng.range(0.3, 0.45);
    Scene {
        size,
        faces: b.faces,
        primitives: b.primitives,
        lights,
        ambient,
        footprints: b.footprints,
        points_of_interest: b.poi,
    }
}

/// A chair: seat slab, back slab and four cylinder legs; the back is on the chair's −b side and the
/// sitter faces +b.
fn add_chair(b: &mut Builder, c: [f64; 2], yaw: f64) {
    let half = 0.22;
    if !b.reserve(c, yaw, [half, half], 0.05) {
        return;
    }
    let tex = if b.rng.chance(0.5) {
        b.wood()
    } else {
        b.grain(0.2, 0.7)
    };
    let seat = 0.45;
    b.add_box(
        c,
        yaw,
        [half, half],
        seat - 0.05,
        0.05,
        PlaneClass::Chair,
        &[tex],
        &[],
    );
    let bb = DVec3::new(-yaw.sin(), yaw.cos(), 0.0);
    let a = DVec3::new(yaw.cos(), yaw.sin(), 0.0);
    let centre = DVec3::new(c[0], c[1], 0.0);
    let back = centre - bb * (half - 0.025);
    b.add_box(
        [back.x, back.y],
        yaw,
        [half, 0.025],
        seat,
        0.45,
        PlaneClass::Chair,
        &[tex],
        &[4],
    );
    for (sa, sb) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let base = centre + a * (sa * (half - 0.03)) + bb * (sb * (half - 0.03));
        b.primitives.push(Primitive::Cylinder {
            base,
            radius: 0.018,
            height: seat - 0.05,
            texture: tex,
        });
    }
    b.poi.push(centre + DVec3::Z * seat);
}
