//! The extent of a global plane: an occupancy grid of square cells in the plane's own 2D frame,
//! turned into boundary polygons (concave, with holes where nothing was seen) and a triangle mesh.
//!
//! Cells are counted sparsely (a hash map), so a plane costs memory in proportion to the area seen.
//! For output the cells become a dense bitmap over their bounding box; a one-cell morphological
//! closing fills the sampling gaps of far views and components smaller than a few cells are dropped
//! as speckle. Boundaries are traced along cell edges (the occupied side on the left, so outer rings
//! run counter-clockwise and holes clockwise), with a left-turn rule at diagonal touches so every
//! ring is simple, then simplified (Douglas–Peucker). The mesh is the same bitmap covered greedily by
//! rectangles, so mesh and boundary describe exactly one region.

use glam::{DVec2, DVec3};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A cell index `(column, row)` in a plane's 2D frame.
pub type Cell = (i32, i32);

/// A fast non-cryptographic hasher for small integer keys (the multiply-rotate scheme of rustc's
/// FxHasher): cell and voxel maps are hit for every observed point, and SipHash would dominate.
#[derive(Debug, Default, Clone, Copy)]
pub struct FxHasher(u64);

impl Hasher for FxHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(u64::from(*b));
        }
    }
    fn write_i32(&mut self, i: i32) {
        self.write_u64(i as u32 as u64);
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// Hash maps keyed by small integers.
pub type FxMap<K, V> = HashMap<K, V, BuildHasherDefault<FxHasher>>;

/// An orthonormal 2D frame on a plane: `X = origin + a·u + b·v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneBasis {
    /// A point on the plane.
    pub origin: DVec3,
    /// First in-plane axis (unit).
    pub u: DVec3,
    /// Second in-plane axis (unit, `normal × u`).
    pub v: DVec3,
}

impl PlaneBasis {
    /// A frame on the plane with unit `normal` through `origin`; `u` is the world axis least aligned
    /// with the normal, made orthogonal, so that `(u, v, normal)` is right-handed.
    pub fn new(normal: DVec3, origin: DVec3) -> Self {
        let a = normal.abs();
        let axis = if a.x <= a.y && a.x <= a.z {
            DVec3::X
        } else if a.y <= a.z {
            DVec3::Y
        } else {
            DVec3::Z
        };
        let u = (axis - normal * axis.dot(normal)).normalize_or_zero();
        Self {
            origin,
            u,
            v: normal.cross(u),
        }
    }

    /// In-plane coordinates of a point (its projection onto the plane).
    pub fn to_2d(&self, x: DVec3) -> DVec2 {
        let d = x - self.origin;
        DVec2::new(d.dot(self.u), d.dot(self.v))
    }

    /// The 3D point of in-plane coordinates.
    pub fn to_3d(&self, p: DVec2) -> DVec3 {
        self.origin + self.u * p.x + self.v * p.y
    }

    /// Unit normal `u × v`.
    pub fn normal(&self) -> DVec3 {
        self.u.cross(self.v)
    }
}

/// Sparse occupancy of a plane.
#[derive(Debug, Clone)]
pub struct Extent {
    basis: PlaneBasis,
    cell_m: f64,
    hits: FxMap<Cell, u32>,
    /// Cells in first-seen order, for cheap subsampling.
    order: Vec<Cell>,
}

impl Extent {
    /// An empty extent with square cells of `cell_m` metres.
    pub fn new(basis: PlaneBasis, cell_m: f64) -> Self {
        Self {
            basis,
            cell_m,
            hits: FxMap::default(),
            order: Vec::new(),
        }
    }

    /// The 2D frame.
    pub fn basis(&self) -> &PlaneBasis {
        &self.basis
    }

    /// Cell size, metres.
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    /// The cell a 3D point projects into.
    pub fn cell_of(&self, x: DVec3) -> Cell {
        let p = self.basis.to_2d(x) / self.cell_m;
        (p.x.floor() as i32, p.y.floor() as i32)
    }

    /// The 3D centre of a cell (on the basis plane).
    pub fn cell_centre(&self, c: Cell) -> DVec3 {
        self.basis.to_3d(DVec2::new(
            (f64::from(c.0) + 0.5) * self.cell_m,
            (f64::from(c.1) + 0.5) * self.cell_m,
        ))
    }

    /// Adds `hits` to a cell; returns true when the cell is new.
    pub fn add(&mut self, cell: Cell, hits: u32) -> bool {
        match self.hits.get_mut(&cell) {
            Some(h) => {
                *h = h.saturating_add(hits);
                false
            }
            None => {
                self.hits.insert(cell, hits);
                self.order.push(cell);
                true
            }
        }
    }

    /// Hits of a cell (0 when never seen).
    pub fn hits(&self, cell: Cell) -> u32 {
        self.hits.get(&cell).copied().unwrap_or(0)
    }

    /// Whether any cell within `radius` cells (Chebyshev) of `cell` was seen.
    pub fn near(&self, cell: Cell, radius: i32) -> bool {
        if self.hits.contains_key(&cell) {
            return true;
        }
        (-radius..=radius).any(|dy| {
            (-radius..=radius).any(|dx| self.hits.contains_key(&(cell.0 + dx, cell.1 + dy)))
        })
    }

    /// Number of cells seen.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether no cell was seen.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Up to `max` cells spread over the first-seen order, with their hits.
    pub fn sample(&self, max: usize) -> impl Iterator<Item = (Cell, u32)> + '_ {
        let step = self.order.len().div_ceil(max.max(1)).max(1);
        self.order.iter().step_by(step).map(|c| (*c, self.hits(*c)))
    }

    /// Every cell with its hits, in first-seen order.
    pub fn cells(&self) -> impl Iterator<Item = (Cell, u32)> + '_ {
        self.order.iter().map(|c| (*c, self.hits(*c)))
    }

    /// The occupied region as a dense bitmap: cells with at least `min_hits`, closed by one cell,
    /// without components smaller than `min_component` cells.
    pub fn shape(&self, min_hits: u32, min_component: usize) -> Shape {
        let kept: Vec<Cell> = self
            .cells()
            .filter(|(_, h)| *h >= min_hits.max(1))
            .map(|(c, _)| c)
            .collect();
        Shape::from_cells(&kept, self.basis, self.cell_m, min_component)
    }
}

/// A dense occupancy bitmap over a bounding box of cells.
#[derive(Debug, Clone)]
pub struct Shape {
    basis: PlaneBasis,
    cell_m: f64,
    /// Cell index of bitmap column 0 / row 0.
    x0: i32,
    y0: i32,
    w: usize,
    h: usize,
    occ: Vec<bool>,
}

/// One polygon of a plane's boundary, in-plane coordinates (metres): a counter-clockwise outer ring
/// and the clockwise rings of its holes. Rings are not closed (the last vertex connects to the first).
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon2 {
    /// Outer ring.
    pub outer: Vec<DVec2>,
    /// Holes.
    pub holes: Vec<Vec<DVec2>>,
}

/// Signed area of a ring (positive when counter-clockwise).
pub fn ring_area(ring: &[DVec2]) -> f64 {
    let n = ring.len();
    (0..n)
        .map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        / 2.0
}

/// Even-odd point-in-ring test.
pub fn point_in_ring(p: DVec2, ring: &[DVec2]) -> bool {
    let n = ring.len();
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

impl Polygon2 {
    /// Area of the outer ring minus its holes, m².
    pub fn area(&self) -> f64 {
        ring_area(&self.outer) + self.holes.iter().map(|h| ring_area(h)).sum::<f64>()
    }

    /// Whether a point lies inside the outer ring and outside every hole.
    pub fn contains(&self, p: DVec2) -> bool {
        point_in_ring(p, &self.outer) && !self.holes.iter().any(|h| point_in_ring(p, h))
    }
}

/// Directions of cell-edge steps: +x, +y, −x, −y.
const STEPS: [(i32, i32); 4] = [(1, 0), (0, 1), (-1, 0), (0, -1)];

impl Shape {
    /// The closed, despeckled bitmap of a set of cells.
    pub fn from_cells(
        cells: &[Cell],
        basis: PlaneBasis,
        cell_m: f64,
        min_component: usize,
    ) -> Self {
        let empty = Self {
            basis,
            cell_m,
            x0: 0,
            y0: 0,
            w: 0,
            h: 0,
            occ: Vec::new(),
        };
        let Some(&(fx, fy)) = cells.first() else {
            return empty;
        };
        let (mut lo, mut hi) = ((fx, fy), (fx, fy));
        for &(x, y) in cells {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        // Two cells of padding: the closing's dilation must not fall off the bitmap.
        let (x0, y0) = (lo.0 - 2, lo.1 - 2);
        let (w, h) = ((hi.0 - lo.0 + 5) as usize, (hi.1 - lo.1 + 5) as usize);
        let mut occ = vec![false; w * h];
        for &(x, y) in cells {
            occ[(y - y0) as usize * w + (x - x0) as usize] = true;
        }
        let mut shape = Self {
            basis,
            cell_m,
            x0,
            y0,
            w,
            h,
            occ,
        };
        shape.close();
        shape.drop_small_components(min_component);
        shape
    }

    fn at(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.w
            && (y as usize) < self.h
            && self.occ[y as usize * self.w + x as usize]
    }

    /// Morphological closing with a 3×3 square: fills one-cell gaps between observed cells.
    fn close(&mut self) {
        let (w, h) = (self.w as i64, self.h as i64);
        let dilated: Vec<bool> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| (-1..=1).any(|dy| (-1..=1).any(|dx| self.at(x + dx, y + dy))))
            .collect();
        let src = Self {
            occ: dilated,
            ..self.clone()
        };
        self.occ = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| {
                // Outside the bitmap counts as empty, so the padding keeps borders honest.
                (-1..=1).all(|dy| (-1..=1).all(|dx| src.at(x + dx, y + dy)))
            })
            .collect();
    }

    fn drop_small_components(&mut self, min_cells: usize) {
        if min_cells <= 1 {
            return;
        }
        let mut seen = vec![false; self.occ.len()];
        let mut stack = Vec::new();
        let mut component = Vec::new();
        for start in 0..self.occ.len() {
            if !self.occ[start] || seen[start] {
                continue;
            }
            component.clear();
            seen[start] = true;
            stack.push(start);
            while let Some(i) = stack.pop() {
                component.push(i);
                let (x, y) = ((i % self.w) as i64, (i / self.w) as i64);
                for (dx, dy) in STEPS {
                    let (nx, ny) = (x + i64::from(dx), y + i64::from(dy));
                    if self.at(nx, ny) {
                        let j = ny as usize * self.w + nx as usize;
                        if !seen[j] {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
            if component.len() < min_cells {
                for &i in &component {
                    self.occ[i] = false;
                }
            }
        }
    }

    /// Occupied cells.
    pub fn cell_count(&self) -> usize {
        self.occ.iter().filter(|o| **o).count()
    }

    /// Occupied area, m².
    pub fn area_m2(&self) -> f64 {
        self.cell_count() as f64 * self.cell_m * self.cell_m
    }

    /// The plane's 2D frame.
    pub fn basis(&self) -> &PlaneBasis {
        &self.basis
    }

    /// Whether the cell a 3D point projects into is occupied.
    pub fn contains_point(&self, x: DVec3) -> bool {
        let p = self.basis.to_2d(x) / self.cell_m;
        let (cx, cy) = (p.x.floor() as i64, p.y.floor() as i64);
        self.at(cx - i64::from(self.x0), cy - i64::from(self.y0))
    }

    /// The 3D point (on the basis plane) at fraction `(a, b)` ∈ [0, 1]² of a cell.
    pub fn point_in_cell(&self, c: Cell, a: f64, b: f64) -> DVec3 {
        self.basis.to_3d(DVec2::new(
            (f64::from(c.0) + a) * self.cell_m,
            (f64::from(c.1) + b) * self.cell_m,
        ))
    }

    /// Occupied cells, as cell indices.
    pub fn occupied(&self) -> impl Iterator<Item = Cell> + '_ {
        self.occ
            .iter()
            .enumerate()
            .filter(|(_, o)| **o)
            .map(|(i, _)| (self.x0 + (i % self.w) as i32, self.y0 + (i / self.w) as i32))
    }

    /// Boundary rings along cell edges, unsimplified, in cell-corner coordinates (integers).
    fn trace_rings(&self) -> Vec<Vec<(i32, i32)>> {
        // Outgoing boundary edges per corner, as a bitmask over STEPS. Corner (i, j) is the lower-left
        // corner of bitmap cell (i, j); the occupied cell lies on the left of every edge.
        let cw = self.w + 1;
        let mut out = vec![0u8; cw * (self.h + 1)];
        let mut edges = 0usize;
        for y in 0..self.h as i64 {
            for x in 0..self.w as i64 {
                if !self.at(x, y) {
                    continue;
                }
                let (cx, cy) = (x as usize, y as usize);
                let mut push = |corner: (usize, usize), dir: u8| {
                    out[corner.1 * cw + corner.0] |= 1 << dir;
                    edges += 1;
                };
                if !self.at(x, y - 1) {
                    push((cx, cy), 0); // bottom, +x
                }
                if !self.at(x + 1, y) {
                    push((cx + 1, cy), 1); // right, +y
                }
                if !self.at(x, y + 1) {
                    push((cx + 1, cy + 1), 2); // top, −x
                }
                if !self.at(x - 1, y) {
                    push((cx, cy + 1), 3); // left, −y
                }
            }
        }
        let mut rings = Vec::new();
        let mut start_search = 0usize;
        while edges > 0 {
            while out[start_search] == 0 {
                start_search += 1;
            }
            let start = (start_search % cw, start_search / cw);
            let mut dir = out[start_search].trailing_zeros() as u8;
            let mut at = start;
            let mut ring = Vec::new();
            loop {
                out[at.1 * cw + at.0] &= !(1 << dir);
                edges -= 1;
                ring.push((self.x0 + at.0 as i32, self.y0 + at.1 as i32));
                let (dx, dy) = STEPS[dir as usize];
                at = (
                    (at.0 as i64 + i64::from(dx)) as usize,
                    (at.1 as i64 + i64::from(dy)) as usize,
                );
                if at == start {
                    break;
                }
                // Left turn first, then straight, then right: diagonal touches split into simple rings.
                let mask = out[at.1 * cw + at.0];
                let Some(next) = [(dir + 1) % 4, dir, (dir + 3) % 4]
                    .into_iter()
                    .find(|d| mask & (1 << d) != 0)
                else {
                    break; // cannot happen on a consistent edge set; end the ring rather than loop
                };
                dir = next;
            }
            rings.push(ring);
        }
        rings
    }

    /// The boundary as polygons (outer ring + holes), in-plane metres, simplified with tolerance
    /// `tolerance_cells` (in cells; 0 keeps every corner).
    pub fn polygons(&self, tolerance_cells: f64) -> Vec<Polygon2> {
        let rings: Vec<Vec<DVec2>> = self
            .trace_rings()
            .into_iter()
            .map(|r| {
                r.into_iter()
                    .map(|(x, y)| DVec2::new(f64::from(x), f64::from(y)))
                    .collect::<Vec<_>>()
            })
            .map(|r| drop_collinear(&r))
            .filter(|r| r.len() >= 3)
            .collect();
        let (outers, holes): (Vec<_>, Vec<_>) = rings.into_iter().partition(|r| ring_area(r) > 0.0);
        let mut polys: Vec<Polygon2> = outers
            .into_iter()
            .map(|outer| Polygon2 {
                outer,
                holes: Vec::new(),
            })
            .collect();
        for hole in holes {
            // A point just on the occupied side (left) of the hole's first edge lies inside its outer
            // ring; the smallest outer ring containing it owns the hole.
            let (a, b) = (hole[0], hole[1 % hole.len()]);
            let d = (b - a).normalize_or_zero();
            let probe = (a + b) / 2.0 + DVec2::new(-d.y, d.x) * 0.25;
            let owner = polys
                .iter_mut()
                .filter(|p| point_in_ring(probe, &p.outer))
                .min_by(|p, q| ring_area(&p.outer).total_cmp(&ring_area(&q.outer)));
            if let Some(p) = owner {
                p.holes.push(hole);
            }
        }
        let to_metres = |r: Vec<DVec2>| -> Vec<DVec2> {
            let r = if tolerance_cells > 0.0 {
                simplify_ring(&r, tolerance_cells)
            } else {
                r
            };
            r.into_iter().map(|p| p * self.cell_m).collect()
        };
        polys
            .into_iter()
            .map(|p| Polygon2 {
                outer: to_metres(p.outer),
                holes: p
                    .holes
                    .into_iter()
                    .map(to_metres)
                    .filter(|h| h.len() >= 3)
                    .collect(),
            })
            .filter(|p| p.outer.len() >= 3)
            .collect()
    }

    /// The occupied cells covered by rectangles (greedy: widest run, then as many rows as match),
    /// each as (lower-left, upper-right) in-plane metres.
    pub fn rectangles(&self) -> Vec<[DVec2; 2]> {
        let mut used = vec![false; self.occ.len()];
        let free = |used: &[bool], x: usize, y: usize| {
            let i = y * self.w + x;
            self.occ[i] && !used[i]
        };
        let mut rects = Vec::new();
        for y in 0..self.h {
            let mut x = 0;
            while x < self.w {
                if !free(&used, x, y) {
                    x += 1;
                    continue;
                }
                let mut x1 = x;
                while x1 < self.w && free(&used, x1, y) {
                    x1 += 1;
                }
                let mut y1 = y + 1;
                while y1 < self.h && (x..x1).all(|xx| free(&used, xx, y1)) {
                    y1 += 1;
                }
                for yy in y..y1 {
                    for xx in x..x1 {
                        used[yy * self.w + xx] = true;
                    }
                }
                let corner = |cx: usize, cy: usize| {
                    DVec2::new(
                        f64::from(self.x0 + cx as i32) * self.cell_m,
                        f64::from(self.y0 + cy as i32) * self.cell_m,
                    )
                };
                rects.push([corner(x, y), corner(x1, y1)]);
                x = x1;
            }
        }
        rects
    }
}

/// Removes vertices that lie on the straight line between their neighbours.
fn drop_collinear(ring: &[DVec2]) -> Vec<DVec2> {
    let n = ring.len();
    (0..n)
        .filter(|&i| {
            let (a, b, c) = (ring[(i + n - 1) % n], ring[i], ring[(i + 1) % n]);
            (b - a).perp_dot(c - b).abs() > 1e-12
        })
        .map(|i| ring[i])
        .collect()
}

/// Douglas–Peucker on a closed ring: split at the vertex farthest from the first, simplify both
/// halves. Rings that would fall below three vertices are kept as they are.
fn simplify_ring(ring: &[DVec2], tolerance: f64) -> Vec<DVec2> {
    let n = ring.len();
    if n <= 4 {
        return ring.to_vec();
    }
    let far = (1..n)
        .max_by(|&i, &j| {
            ring[i]
                .distance_squared(ring[0])
                .total_cmp(&ring[j].distance_squared(ring[0]))
        })
        .unwrap_or(n / 2);
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[far] = true;
    let closed: Vec<DVec2> = ring
        .iter()
        .copied()
        .chain(std::iter::once(ring[0]))
        .collect();
    douglas_peucker(&closed, 0, far, tolerance, &mut keep);
    douglas_peucker(&closed, far, n, tolerance, &mut keep);
    let out: Vec<DVec2> = (0..n).filter(|&i| keep[i]).map(|i| ring[i]).collect();
    if out.len() >= 3 { out } else { ring.to_vec() }
}

fn douglas_peucker(points: &[DVec2], a: usize, b: usize, tolerance: f64, keep: &mut [bool]) {
    if b <= a + 1 {
        return;
    }
    let (pa, pb) = (points[a], points[b]);
    let ab = pb - pa;
    let len = ab.length();
    let dist = |p: DVec2| {
        if len < 1e-12 {
            p.distance(pa)
        } else {
            ab.perp_dot(p - pa).abs() / len
        }
    };
    let (mut best, mut best_d) = (a, -1.0);
    for (i, p) in points.iter().enumerate().take(b).skip(a + 1) {
        let d = dist(*p);
        if d > best_d {
            best = i;
            best_d = d;
        }
    }
    if best_d > tolerance {
        keep[best % keep.len()] = true;
        douglas_peucker(points, a, best, tolerance, keep);
        douglas_peucker(points, best, b, tolerance, keep);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn basis() -> PlaneBasis {
        PlaneBasis::new(DVec3::Z, DVec3::ZERO)
    }

    fn shape_of(cells: &[Cell]) -> Shape {
        Shape::from_cells(cells, basis(), 1.0, 1)
    }

    fn square(x0: i32, y0: i32, n: i32) -> Vec<Cell> {
        (y0..y0 + n)
            .flat_map(|y| (x0..x0 + n).map(move |x| (x, y)))
            .collect()
    }

    #[test]
    fn basis_is_orthonormal_and_round_trips() {
        for n in [
            DVec3::X,
            DVec3::new(0.3, -0.8, 0.52).normalize_or_zero(),
            DVec3::NEG_Z,
        ] {
            let b = PlaneBasis::new(n, DVec3::new(1.0, 2.0, 3.0));
            assert!(b.u.dot(n).abs() < 1e-12 && b.v.dot(n).abs() < 1e-12);
            assert!((b.normal() - n).length() < 1e-12);
            let p = DVec2::new(0.7, -1.3);
            assert!((b.to_2d(b.to_3d(p)) - p).length() < 1e-12);
        }
    }

    #[test]
    fn a_square_has_one_ccw_ring_of_four_corners_and_its_area() {
        let s = shape_of(&square(0, 0, 3));
        let polys = s.polygons(0.0);
        assert_eq!(polys.len(), 1);
        assert_eq!(polys[0].outer.len(), 4);
        assert!(polys[0].holes.is_empty());
        assert!((polys[0].area() - 9.0).abs() < 1e-12);
        assert!((s.area_m2() - 9.0).abs() < 1e-12);
        assert!(ring_area(&polys[0].outer) > 0.0);
    }

    #[test]
    fn a_frame_has_a_hole_and_its_area_excludes_it() {
        // 7×7 square minus its central 3×3: a hole bigger than the closing can fill.
        let cells: Vec<Cell> = square(0, 0, 7)
            .into_iter()
            .filter(|&(x, y)| !((2..5).contains(&x) && (2..5).contains(&y)))
            .collect();
        let polys = shape_of(&cells).polygons(0.0);
        assert_eq!(polys.len(), 1);
        assert_eq!(polys[0].holes.len(), 1);
        assert!(ring_area(&polys[0].holes[0]) < 0.0);
        assert!((polys[0].area() - 40.0).abs() < 1e-12);
        assert!(polys[0].contains(DVec2::new(0.5, 0.5)));
        assert!(!polys[0].contains(DVec2::new(3.5, 3.5)));
    }

    #[test]
    fn closing_fills_single_cell_gaps_but_not_the_outside() {
        let cells: Vec<Cell> = square(0, 0, 5)
            .into_iter()
            .filter(|&c| c != (2, 2) && c != (1, 3))
            .collect();
        let s = shape_of(&cells);
        assert_eq!(s.cell_count(), 25);
        let polys = s.polygons(0.0);
        assert_eq!(polys.len(), 1);
        assert!(polys[0].holes.is_empty());
    }

    #[test]
    fn an_l_shape_is_concave_and_meshes_into_exact_rectangles() {
        let mut cells = square(0, 0, 4);
        cells.retain(|&(x, y)| !(x >= 2 && y >= 2));
        let s = shape_of(&cells);
        let polys = s.polygons(0.0);
        assert_eq!(polys[0].outer.len(), 6);
        assert!((polys[0].area() - 12.0).abs() < 1e-12);
        let rect_area: f64 = s
            .rectangles()
            .iter()
            .map(|[a, b]| (b.x - a.x) * (b.y - a.y))
            .sum();
        assert!((rect_area - 12.0).abs() < 1e-12);
        assert_eq!(s.rectangles().len(), 2);
    }

    #[test]
    fn separate_pieces_give_separate_polygons_and_speckle_is_dropped() {
        let mut cells = square(0, 0, 4);
        cells.extend(square(10, 0, 4));
        cells.push((20, 20));
        let s = Shape::from_cells(&cells, basis(), 1.0, 4);
        let polys = s.polygons(0.0);
        assert_eq!(polys.len(), 2);
        assert_eq!(s.cell_count(), 32);
    }

    #[test]
    fn diagonal_touch_splits_into_simple_rings() {
        // Two 3×3 blocks touching at one corner (too far apart for the closing to bridge).
        let mut cells = square(0, 0, 3);
        cells.extend(square(3, 3, 3));
        let s = Shape::from_cells(&cells, basis(), 1.0, 1);
        // The closing bridges the touching corner; either way every ring must be simple: no corner
        // repeats within a ring.
        for p in s.polygons(0.0) {
            let mut corners: Vec<(i64, i64)> = p
                .outer
                .iter()
                .map(|v| (v.x.round() as i64, v.y.round() as i64))
                .collect();
            let n = corners.len();
            corners.sort_unstable();
            corners.dedup();
            assert_eq!(corners.len(), n);
        }
    }

    #[test]
    fn simplification_keeps_area_close_on_a_staircase() {
        // A disc of radius 20 cells: simplified at 0.75 cell the area stays within 3 %.
        let cells: Vec<Cell> = (-20..20)
            .flat_map(|y| (-20..20).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let (fx, fy) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
                fx * fx + fy * fy <= 400.0
            })
            .collect();
        let s = shape_of(&cells);
        let raw = s.polygons(0.0);
        let simple = s.polygons(0.75);
        assert!(simple[0].outer.len() < raw[0].outer.len() / 2);
        let rel = (simple[0].area() - raw[0].area()).abs() / raw[0].area();
        assert!(rel < 0.03, "{rel}");
    }

    #[test]
    fn extent_counts_hits_and_finds_near_cells() {
        let mut e = Extent::new(basis(), 0.05);
        let c = e.cell_of(DVec3::new(0.12, -0.01, 0.0));
        assert_eq!(c, (2, -1));
        assert!(e.add(c, 1));
        assert!(!e.add(c, 2));
        assert_eq!(e.hits(c), 3);
        assert!(e.near((4, -1), 2));
        assert!(!e.near((5, -1), 2));
        let centre = e.cell_centre(c);
        assert!((centre - DVec3::new(0.125, -0.025, 0.0)).length() < 1e-12);
    }
}
