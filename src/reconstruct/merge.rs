//! Merging of neighbouring candidate regions that lie on one plane: their union is planar (the
//! median relative inverse-depth residual of each region's pixels to the pooled union plane is
//! below `merge_depth`), their normals agree and their mean colours are close (photometric
//! consistency), unless they stand on the floor along lines at different distances or one is
//! textured and the other flat. Greedy, best union first, in passes until nothing merges.

use super::grid::{FrameGrid, Residuals};
use super::{Candidate, ReconstructConfig, contact, tilt};
use crate::detect::Detections;
use crate::raster::Raster;
use crate::stats::median;
use glam::DVec3;

/// Two regions are merge neighbours where they come within this many grid pixels of each other
/// along a row or a column, not only where they touch: floor tiles parted by grout lines (seed 3,
/// frame 180 in `--dump`: every tile its own plane), which do not merge with the darker grout,
/// merge with each other across it. 100-frame subsets (seeds 5 / 1 / 3 / 7), plane AP 0.788 /
/// 0.719 / 0.747 / 0.611 at 1 (touching only), 0.788 / 0.741 / 0.749 / 0.611 at 2, 0.788 / 0.750
/// / 0.757 / 0.611 at 3, 0.788 / 0.755 / 0.754 / 0.611 at 4 and 0.788 / 0.761 / 0.754 / 0.610 at
/// 5, where seed-3 stitched AbsRel was 0.0508 against 0.0486–0.0489 at 1–3. Full 300-frame rooms,
/// 1 → 3: AP 0.783 / 0.684 / 0.750 / 0.608 → 0.782 / 0.711 / 0.762 / 0.607, the seed-3 map's
/// offset error 2.23 → 2.34 cm and F-score 0.809 → 0.793 (its walls fused 0.1–0.2 cm farther off).
pub const MERGE_NEIGHBOUR_REACH: usize = 3;
/// Merging runs in passes of one merge per region (scores of touched regions go stale) until
/// nothing merges, at most this many: a wall over-segmented into n stripes needs about log₂ n
/// passes (the earlier fixed 3 left a striped wall in five or more pieces).
const MAX_MERGE_PASSES: usize = 16;
/// A merge side is thin where its footprint is narrower than this (`PlaneFit::footprint_width`,
/// normalised image units: about a 20-pixel strip at a focal length of 577 px).
const THIN_FOOTPRINT_WIDTH: f64 = 0.01;
/// A pair with a thin side merges across the angle gate only with mean colours closer than this
/// (0–255 per channel, L2) …
const THIN_MERGE_COLOUR: f64 = 30.0;
/// … and both sides within this fraction of `merge_depth` of the union's plane. The thin pairs
/// over the angle gate that `merge_depth` alone would merge (100-frame subsets, 10th–90th
/// percentile): on seed 1's striped wallpaper 5–34 colour levels apart and 0.007–0.042 off their
/// union (median 0.019); on seed 7 10–45 levels and 0.018–0.046 (median 0.034).
const THIN_MERGE_DEPTH_FRACTION: f32 = 0.5;
/// … and where both sides are upright within this many degrees (they differ in azimuth only, as a
/// stripe's noisy normal does). Without this condition seed 3's map confirmed a false upright
/// plane at floor height (precision 0.75 → 0.60), presumably a thin floor strip along a wall's
/// foot, which lies on the wall's plane at their contact line (not traced).
const THIN_MERGE_MAX_TILT: f64 = 20.0;
/// Two upright regions whose floor contacts lie this far apart along their union's normal
/// (relative to the farther) do not merge: a cabinet front before its wall, of a colour near the
/// wall's, whose plane MVS depth lies within `merge_depth` of the wall's (seed-3 frame 98: merged,
/// the wall took the cabinet's floor line and stood in front of itself; that frame's stitched
/// AbsRel 0.057 → 0.030 with this gate). Full 300-frame rooms,
/// seeds 5 / 1 / 3 / 7: plane AP 0.740 / 0.614 / 0.690 / 0.603 → 0.742 / 0.614 / 0.721 / 0.607,
/// AP@0.2 m 0.656 / 0.551 / 0.576 / 0.503 → 0.658 / 0.551 / 0.622 / 0.504, seed-3 map precision
/// 0.75 → 1.0 (F-score 0.709 → 0.809), seed-7 stitched AbsRel 0.0307 → 0.0314; 100-frame subsets
/// at 0.04 / 0.06 / 0.10: seed-3 AP 0.724 / 0.724 / 0.704, the others within 0.001.
const CONTACTS_APART_FRACTION: f64 = 0.06;
/// … where each has at least this many floor contacts (100-frame subsets at 3 / 6 / 12: seed-3
/// AP 0.725 / 0.724 / 0.721, the other rooms within 0.001).
const MERGE_MIN_FLOOR_CONTACTS: usize = 6;
/// Mean fine texture (colour standard deviation, 0–255) at or below which both regions of a pair
/// count as flat, so `merge_texture_ratio` does not apply: the ratio of two noise levels says
/// nothing (1.6 and a floor of 2, 4 or 8 gave subset plane AP within 0.002 of each other).
const FLAT_TEXTURE: f64 = 4.0;

/// The grid pixels of each candidate region (its detector label), for residual medians over
/// regions and their unions.
pub struct RegionPixels<'a> {
    grid: &'a FrameGrid<'a>,
    pixels: Vec<Vec<(u32, u32)>>,
    min_reliable_fraction: f32,
}

impl<'a> RegionPixels<'a> {
    /// The pixels of regions `0..regions` by their `labels` (others are left out).
    pub fn new(
        grid: &'a FrameGrid<'a>,
        labels: &Raster<u32>,
        regions: usize,
        config: &ReconstructConfig,
    ) -> Self {
        let gwu = grid.size.0 as usize;
        let mut pixels: Vec<Vec<(u32, u32)>> = vec![Vec::new(); regions];
        for (i, &l) in labels.as_slice().iter().enumerate() {
            if (l as usize) < pixels.len() {
                pixels[l as usize].push(((i % gwu) as u32, (i / gwu) as u32));
            }
        }
        Self {
            grid,
            pixels,
            min_reliable_fraction: config.min_reliable_fraction,
        }
    }

    /// The median residual to the plane `q` of every second pixel of the regions `members`
    /// (`f32::INFINITY` without any). `outline_ok`: whether the median may be over the reliable
    /// pixels alone (see `Residuals::median`); merges never do, since a textureless object's
    /// interior would otherwise be glued to the textured surface behind it on the strength of the
    /// surface's pixels alone.
    pub fn residual(&self, q: DVec3, members: &[usize], outline_ok: bool) -> f32 {
        let mut r = Residuals::default();
        for &m in members {
            for &(x, y) in self.pixels[m].iter().step_by(2) {
                if let Some(res) = self.grid.residual(q, x, y) {
                    r.push(res, outline_ok && self.grid.reliable(x, y));
                }
            }
        }
        r.median(self.min_reliable_fraction)
            .unwrap_or(f32::INFINITY)
    }

    /// The merge's depth test: the larger of two regions' median residuals (over all their
    /// pixels) to the plane `q` of their union. Each side must lie on it: a median over the union
    /// alone lets a large floor swallow the small desk top parallel to it.
    pub fn sides_off_plane(&self, q: DVec3, ca: &Candidate, cb: &Candidate) -> f32 {
        self.residual(q, &ca.members, false)
            .max(self.residual(q, &cb.members, false))
    }
}

/// Pairs of regions (lower label first) that come within [`MERGE_NEIGHBOUR_REACH`] grid pixels
/// of each other along a row or a column.
fn neighbour_pairs(labels: &Raster<u32>, regions: usize) -> Vec<(usize, usize)> {
    let (gw, gh) = labels.size();
    let (gwu, ghu) = (gw as usize, gh as usize);
    let labels = labels.as_slice();
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for y in 0..ghu {
        for x in 0..gwu {
            let a = labels[y * gwu + x] as usize;
            for (dx, dy) in (1..=MERGE_NEIGHBOUR_REACH).flat_map(|d| [(d, 0), (0, d)]) {
                let (xx, yy) = (x + dx, y + dy);
                if xx < gwu && yy < ghu {
                    let b = labels[yy * gwu + xx] as usize;
                    if a != b && a < regions && b < regions {
                        pairs.push((a.min(b), a.max(b)));
                    }
                }
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    pairs
}

/// Merges the candidates `cands` (one per region of `det`) that lie on one plane: a merged
/// region's candidate absorbs the other's, which is left empty (no members). Where the stream's
/// floor `floor_q` (camera frame) is known, each candidate first records where it meets it
/// ([`Candidate::floor_contacts`]). `up_cam` is the camera-frame world up, where known. Returns,
/// per surviving candidate, the candidates it was kept apart from by texture alone (see
/// `merge_texture_ratio`): a blank wall kept apart from the textured window on it may take their
/// union's plane.
pub fn merge_candidates(
    cands: &mut [Candidate],
    det: &Detections,
    regions: &RegionPixels,
    config: &ReconstructConfig,
    up_cam: Option<DVec3>,
    floor_q: Option<DVec3>,
) -> Vec<Vec<usize>> {
    let pairs = neighbour_pairs(&det.labels, cands.len());
    // Where each region meets the stream's floor: regions on it (their pixels fit its plane) are
    // the floor. Two upright regions standing on it along lines at different distances are two
    // surfaces, however well their pixels fit one plane (see `CONTACTS_APART_FRACTION`).
    if let Some(floor_q) = floor_q {
        let (gw, gh) = regions.grid.size;
        let mut on_floor = Raster::filled(gw, gh, false);
        for (k, c) in cands.iter().enumerate() {
            if c.s > 0.0 && regions.residual(floor_q, &[k], true) < config.merge_depth {
                for &(x, y) in &regions.pixels[k] {
                    *on_floor.get_mut(x, y) = true;
                }
            }
        }
        for (k, inst) in det.instances.iter().enumerate() {
            let (xs, ys) = inst.grid_box(det.scale);
            let bbox = [xs.start, ys.start, xs.end, ys.end];
            cands[k].floor_contacts =
                contact::floor_contacts(&inst.mask, bbox, &on_floor, &regions.grid.k, floor_q);
        }
    }
    // Whether two regions meet the floor along lines at different distances from the plane `q`.
    let contacts_apart = |ca: &Candidate, cb: &Candidate, q: DVec3| -> bool {
        let Some(n) = q.try_normalize() else {
            return false;
        };
        let distance = |c: &Candidate| {
            (c.floor_contacts.len() >= MERGE_MIN_FLOOR_CONTACTS)
                .then(|| median(c.floor_contacts.iter().map(|x| n.dot(*x)).collect()))
                .flatten()
        };
        match (distance(ca), distance(cb)) {
            (Some(a), Some(b)) => (a - b).abs() > CONTACTS_APART_FRACTION * a.abs().max(b.abs()),
            _ => false,
        }
    };
    // Whether one region is textured and the other flat (see `merge_texture_ratio`).
    let textures_differ = |ca: &Candidate, cb: &Candidate| -> bool {
        let (ta, tb) = (
            ca.texture / ca.pixels.max(1.0),
            cb.texture / cb.pixels.max(1.0),
        );
        let ratio = f64::from(config.merge_texture_ratio);
        ratio > 0.0 && ta.max(tb) > FLAT_TEXTURE && ta.max(tb) > ratio * ta.min(tb)
    };
    let mut parent: Vec<usize> = (0..cands.len()).collect();
    let cos_gate = f64::from(config.merge_angle_deg).to_radians().cos();
    // Pairs refused by texture alone before the depth test.
    let mut texture_partners: Vec<(usize, usize)> = Vec::new();
    for _pass in 0..MAX_MERGE_PASSES {
        let mut roots: Vec<(usize, usize)> = pairs
            .iter()
            .map(|&(a, b)| {
                (
                    union_find_root(&mut parent, a),
                    union_find_root(&mut parent, b),
                )
            })
            .filter(|(a, b)| a != b)
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        roots.sort_unstable();
        roots.dedup();
        let mut scored: Vec<(f32, usize, usize)> = roots
            .iter()
            .filter_map(|&(a, b)| {
                let (ca, cb) = (&cands[a], &cands[b]);
                // A region with no pooled plane (no pixel with σ > 0.5: a stripe one grid pixel
                // wide) has no normal to disagree with; it joins a neighbour on colour and depth.
                // On seed 1's striped wallpaper such stripes parted walls into pieces that never
                // touched (frame 100: three); full room plane AP 0.567 → 0.614, AP@0.2 m 0.514 →
                // 0.551, seeds 5 / 3 / 7 unchanged within 0.001.
                let unpooled = ca.s <= 0.0 || cb.s <= 0.0;
                if ca.s <= 0.0 && cb.s <= 0.0 {
                    return None;
                }
                let cos = if unpooled {
                    1.0
                } else {
                    ca.q().normalize_or_zero().dot(cb.q().normalize_or_zero())
                };
                let colour =
                    (ca.colour / ca.pixels.max(1.0) - cb.colour / cb.pixels.max(1.0)).length();
                let union = ca.pooled_with(cb);
                // The pooled normal of a thin region (a stripe of a striped wall) says little across
                // it: such a pair may merge whatever the angle where their colours are closer and
                // both lie closer on the union's plane.
                let tilted = cos <= cos_gate;
                let upright = |c: &Candidate| {
                    up_cam
                        .and_then(|up| tilt(c.q(), up))
                        .is_some_and(|t| t < THIN_MERGE_MAX_TILT.to_radians())
                };
                let thin = tilted
                    && ca.fit.footprint_width().min(cb.fit.footprint_width())
                        < THIN_FOOTPRINT_WIDTH
                    && upright(ca)
                    && upright(cb);
                if (tilted && !(thin && colour < THIN_MERGE_COLOUR))
                    || colour >= f64::from(config.merge_colour)
                {
                    return None;
                }
                let q = union.q();
                if upright(&union) && contacts_apart(ca, cb, q) {
                    return None;
                }
                if upright(&union) && textures_differ(ca, cb) {
                    texture_partners.push((a, b));
                    return None;
                }
                let r = regions.sides_off_plane(q, ca, cb);
                let gate = if tilted {
                    config.merge_depth * THIN_MERGE_DEPTH_FRACTION
                } else {
                    config.merge_depth
                };
                (r < gate).then_some((r, a, b))
            })
            .collect();
        if scored.is_empty() {
            break;
        }
        scored.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut touched = vec![false; cands.len()];
        for (_, a, b) in scored {
            let (ra, rb) = (
                union_find_root(&mut parent, a),
                union_find_root(&mut parent, b),
            );
            // One merge per region per pass: the scores of touched regions are stale.
            if ra == rb || touched[ra] || touched[rb] {
                continue;
            }
            touched[ra] = true;
            touched[rb] = true;
            parent[rb] = ra;
            let moved = std::mem::replace(&mut cands[rb], Candidate::empty());
            cands[ra].absorb(moved);
        }
    }
    let mut partners: Vec<Vec<usize>> = vec![Vec::new(); cands.len()];
    for (a, b) in texture_partners {
        let (ra, rb) = (
            union_find_root(&mut parent, a),
            union_find_root(&mut parent, b),
        );
        if ra != rb {
            partners[ra].push(rb);
            partners[rb].push(ra);
        }
    }
    // A pair refused in several passes is recorded once per pass.
    for p in &mut partners {
        p.sort_unstable();
        p.dedup();
    }
    partners
}

fn union_find_root(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}
