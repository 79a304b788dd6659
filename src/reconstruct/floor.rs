//! The floor of a frame and what stands on it. The camera's height above the floor comes from the
//! frame's farthest large level plane below it, checked against the stream's floor, which it
//! updates. Then, against that floor: regions whose pixels lie on it are floor, and so are large
//! blank ones of its colour (`FloorColour`) whatever their MVS depth; slanted or
//! non-planar regions standing on it (plane MVS failing on a blank or far wall) take the upright
//! plane of their floor-contact line; regions standing on a corner are cut into its two walls;
//! upright planes take their distance (and, where the contact is long, their azimuth) from where
//! they meet it (`contact`); and upright planes that do not rise from it are dropped.

use super::grid::{FrameGrid, Residuals};
use super::{
    FACE_MIN_FLOOR_CONTACTS, FLOOR_HEIGHT_M, Kept, LEVEL_DEG, ReconstructConfig, contact,
    near_height, tilt,
};
use crate::geometry::{FloorEstimator, Intrinsics, manhattan};
use crate::raster::Raster;
use crate::stats::median;
use glam::DVec3;

/// A non-planar region is taken for the stream's floor where at least this share of its pixels'
/// rays meet that floor ahead of the camera and their median residual to it is within the
/// planarity gate.
const ON_FLOOR_MIN_SHARE: f64 = 0.9;
/// A slanted region takes the upright plane of its floor-contact line where its pixels' median
/// relative inverse-depth residual to that plane is at most this: a loose check, since its MVS
/// depth is what failed, that still refuses an occlusion edge (floor seen far behind the region).
/// Measured on four 300-frame rooms (100 frames each, a first version of the line fit): 0.15,
/// 0.3 and no check gave AP@0.2 m 0.464 / 0.466 / 0.466 and seed-5 stitched AbsRel
/// 0.0402 / 0.0387 / 0.0419.
const SLANTED_MAX_RESIDUAL: f32 = 0.3;
/// … unless under this fraction of its pixels are reliable (`min_matchability`): a blank region,
/// whose matched pixels lie on its outline and take the depth of what occludes it. In the seed-3
/// room a white wall behind a lamp (frame 250) had 2.4 % reliable pixels and a residual of 0.91 to
/// its contact line, which lay within 1 cm of the GT wall (the other regions of that frame:
/// 6.5–74 %). Measured on four 300-frame rooms (100 frames each): 0.05, 0.1 and 0.2 gave mean
/// plane AP 0.631 / 0.632 / 0.632 and seed-7 stitched AbsRel 0.0472 / 0.0502 / 0.0502.
const BLANK_MAX_RELIABLE: f64 = 0.05;
/// An upright plane off the wall directions takes the plane of its floor-contact line, turned
/// further than a refit may ([`contact`]'s 10°), where its pixels' median residual to it is at
/// most this (it fits them: plane MVS turned the azimuth, it did not fail) … Measured on four
/// 300-frame rooms (seeds 5 / 1 / 3 / 7, full sequences), before the stream floor came from near
/// points: AP@0.2 m 0.579 / 0.502 / 0.517 / 0.404 without the turn; 0.594 / 0.502 / 0.552 / 0.417
/// at 0.1, 0.600 / 0.502 / 0.557 / 0.417 at 0.15 and 0.606 / 0.502 / 0.558 / 0.417 at 0.3, where
/// a false upright plane at the seed-3 floor got into the map (these without the turn limit).
const TURNED_MAX_RESIDUAL: f32 = 0.15;
/// … and the turn is at most this, degrees: far walls of the seed-5 room came 30–35° off; the
/// noisy contacts of the seed-7 room's far corner at 6 m gave lines 45–60° from the pooled planes,
/// and a false plane in the map. With the floor from near points as now, the turn moved AP@0.2 m
/// from 0.580 / 0.502 / 0.516 / 0.403 to 0.599 / 0.502 / 0.554 / 0.415, the map alike (precision
/// / recall / F-score 0.938 / 0.533 / 0.814 and 0.938 / 0.533 / 0.813). Before that floor, the
/// turn had cost the map (recall 0.533 → 0.491; the in-memory seed-5 room of `tests/map.rs`
/// F-score 0.79 → 0.70, a far wall 5.4 cm off): contact refits of far walls carried the floor's
/// error, magnified.
const TURNED_MAX_DEG: f64 = 45.0;
/// An upright plane must rise from the floor: the median height above the stream's floor of its
/// pixels' points on the plane is at least this, metres. Patches of floor given an upright plane
/// (by MVS or by their floor-contact line) meet it below the floor: on the seed-3 300-frame room
/// such patches (floor tiles, in the dumps), mostly in the lower half of the view, made a false
/// 0.67 m² upright plane in the map (21 of its 22 observations' points 3–7 cm below the floor on
/// average, one 9 cm above; map precision 0.600 → 0.750 there).
const UPRIGHT_MIN_HEIGHT_M: f64 = 0.05;

/// The distance of plane `q` where it is level below the camera (its normal, pointing from the
/// camera towards the plane, within [`LEVEL_DEG`] of down; `up` the camera-frame world up).
pub fn horizontal_below(q: DVec3, up: DVec3) -> Option<f64> {
    let n = q.try_normalize()?;
    (n.dot(-up) > LEVEL_DEG.to_radians().cos()).then(|| 1.0 / q.length())
}

/// The camera's height above the floor in one frame.
pub struct FloorHeights {
    /// From the frame's own lowest large level plane, where it has one.
    pub own: Option<f64>,
    /// The one its planes are classed by: the frame's own, unless the stream's floor (known before
    /// this frame) differs from it by [`FLOOR_HEIGHT_M`] or more.
    pub camera: Option<f64>,
}

/// The camera's height above the floor: the farthest large level plane of `kept` below the camera
/// (its distance is the camera height) where it is the floor the stream has seen (or the stream
/// has none yet); else the stream's floor. The frame's own height updates the stream's floor
/// `floor` (world up `world_up`, camera centre `camera`, both world); `stream_height` is the
/// camera's height above the stream's floor before this frame, `up_cam` the camera-frame world
/// up.
pub fn frame_floor(
    kept: &[Kept],
    grid: &FrameGrid,
    up_cam: Option<DVec3>,
    world_up: Option<DVec3>,
    camera: DVec3,
    floor: &mut FloorEstimator,
    stream_height: Option<f64>,
) -> FloorHeights {
    let lowest = kept
        .iter()
        .filter(|k| k.planar && k.area as f64 > 0.03 * grid.len() as f64)
        .filter_map(|k| {
            Some((
                horizontal_below(k.q, up_cam?)?,
                k.area as f64 / grid.len() as f64,
                k,
            ))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0));
    // The camera's height above it from the region's near points rather than its pooled plane
    // (whose least squares weigh every pixel alike), both for the stream's floor (which fixes the
    // contact refits, whose distance error is the floor's relative error times the wall's depth)
    // and for this frame's own: a stream starting at seed 5's frame 240 sees a sofa seat as its
    // lowest surface, near points 1.1 m below the camera, pooled plane 1.96–2.48 m (classes of
    // frames 240–299, semantic mAP 0.562 → 0.621 with the near height).
    let lowest = lowest.map(|(dist, weight, k)| {
        let near = up_cam.and_then(|up_c| near_height(k, up_c, grid));
        (near.unwrap_or(dist), weight)
    });
    let own_height = lowest.map(|(height, _)| height);
    if let (Some(up), Some((height, weight))) = (world_up, lowest) {
        floor.observe(up, camera.dot(up) - height, weight);
    }
    // A frame's lowest surface farther than FLOOR_HEIGHT_M from the stream's floor is not the
    // floor: above it, a close look at a sofa; below it, a wrong level plane (a far wall snapped
    // level). Taken as the floor, the latter put the real floor 0.6–0.9 m above it, classed as
    // table or cabinet (seed-5 300-frame room, frames 63–90).
    let camera_height = match stream_height {
        Some(h) if own_height.is_none_or(|d| (d - h).abs() >= FLOOR_HEIGHT_M) => Some(h),
        _ => own_height,
    };
    FloorHeights {
        own: own_height,
        camera: camera_height,
    }
}

/// A large non-planar region whose MVS depth misses the stream's floor (a carpet whose texture
/// the working scale blurs away) is floor where its mean colour lies within this distance (RGB,
/// 0–255) of the colour the stream's floor has shown where its depth did fit …
const FLOOR_COLOUR_MATCH: f64 = 12.0;
/// … it covers at least this share of the grid …
const FLOOR_COLOUR_MIN_AREA: f64 = 0.05;
/// … and under this share of its pixels matched (`min_matchability`): its MVS depth is the blur's,
/// not evidence of a surface off the floor (the seed-1 carpet regions of frames 243–297 after the
/// 2026-12-24 walk fix: 20–25 % matched, colour 4–13 from the remembered floor's).
const FLOOR_COLOUR_MAX_RELIABLE: f64 = 0.3;
/// The remembered floor colour follows each frame's fitting floor regions by this weight.
const FLOOR_COLOUR_RATE: f64 = 0.2;

/// The colour of the stream's floor where its depth fitted it, remembered across frames.
#[derive(Debug, Clone, Copy, Default)]
pub struct FloorColour(Option<DVec3>);

impl FloorColour {
    /// The remembered colour, `None` before a region fitted the floor.
    pub fn get(&self) -> Option<DVec3> {
        self.0
    }

    /// Follows one frame's area-weighted mean colour of the regions that fitted the floor.
    pub fn observe(&mut self, colour: DVec3) {
        self.0 = Some(match self.0 {
            Some(c) => c + (colour - c) * FLOOR_COLOUR_RATE,
            None => colour,
        });
    }
}

/// What [`settle_on_floor`] settles the regions against.
#[derive(Debug, Clone, Copy)]
pub struct FloorScene {
    /// The camera-frame world up.
    pub up: DVec3,
    /// The camera's height above the floor its planes are classed by ([`FloorHeights::camera`]).
    pub camera_height: f64,
    /// The camera's height above the floor they stand on: the stream's, or the frame's own until
    /// the stream has one.
    pub floor_height: f64,
    /// Whether that is the stream's floor. Before the stream has one, the frame's own (which can
    /// be 13 % off: seed 5's first frames) only finds corners (see `split_corner`); every other
    /// rule here waits.
    pub floor_of_stream: bool,
    /// The stream's dominant wall direction (camera frame), where known and used for holding.
    pub wall_axis: Option<DVec3>,
    /// The colour of the stream's floor ([`FloorColour`]).
    pub floor_colour: Option<DVec3>,
}

/// Settles the regions `kept` against the floor of `scene` (see the module docs): some become
/// floor, some take the upright plane of the line where they meet it, some are cut in two at a
/// corner (the pieces appended), and upright planes that do not rise from it are marked
/// non-planar. The floor is the stream's where it has one: fused over many frames, where a
/// frame's own can be 10 % off.
pub fn settle_on_floor(
    kept: &mut Vec<Kept>,
    scene: &FloorScene,
    grid: &FrameGrid,
    config: &ReconstructConfig,
) -> Option<DVec3> {
    let FloorScene {
        up,
        camera_height: cam_h,
        floor_height: floor_h,
        floor_of_stream,
        wall_axis: manhattan_cam,
        floor_colour,
    } = *scene;
    let floor_q = -up / floor_h;
    let manhattan_snap = f64::from(config.manhattan_snap_deg).to_radians();
    // The median residual of a region's pixels to the stream's floor, where nearly every
    // pixel's ray meets the floor ahead (a wall reaching above the horizon has no floor
    // residual).
    let floor_residual = |k: &Kept| -> Option<f32> {
        let mut residuals = Residuals::default();
        let mut total = 0usize;
        for (x, y) in k.pixels() {
            total += 1;
            if let Some(r) = grid.residual(floor_q, x, y) {
                residuals.push(r, grid.reliable(x, y));
            }
        }
        (residuals.all.len() as f64 >= ON_FLOOR_MIN_SHARE * total as f64)
            .then(|| residuals.median(config.min_reliable_fraction))
            .flatten()
    };
    // A region that fits no plane of its own, or only one that is not upright, but whose
    // pixels mostly lie on the stream's floor is floor.
    // - Slanted: the pooled plane of a floor region holding a few table-leg or clutter pixels
    //   is pulled off level, and then no wall beside it had a floor to stand on; a tiled floor
    //   under a table in the seed-3 room (frame 210) pooled to a plane 41.5° off level with a
    //   residual of 0.051, just planar. With it, full sequences AP 0.623 → 0.626, AP@0.2 m
    //   0.527 → 0.533, stitched AbsRel 0.0558 → 0.0539 (seed 3 0.0875 → 0.0811); HoloLens
    //   sample 0.0837 → 0.0832.
    // - Near level: a floor region whose pixels refused the gravity snap keeps its frame's
    //   MVS tilt (seed-5 frames 270–293: 5–10° off level in 17 of the 24, mean floor depth
    //   error 0.10–0.19 m there against 0.02–0.04 m in the level ones), and one held level
    //   at floor height keeps its frame's height (0.7–4.4 cm high in frames 265–269) where
    //   the stream's is fused. Full sequences: stitched AbsRel 0.0476 → 0.0464 (seed 5
    //   0.0248 → 0.0226, seed 7 0.0381 → 0.0372), AP@0.2 m 0.557 → 0.557 (seed 7 0.493 →
    //   0.495, seed 3 0.572 → 0.569); HoloLens sample 0.0833 → 0.0815.
    let may_be_floor = |q: DVec3| {
        tilt(q, up).is_some_and(|t| {
            let held_level = t.sin() > 1.0 - 1e-9;
            t >= contact::UPRIGHT_DEG.to_radians()
                && (!held_level
                    || horizontal_below(q, up)
                        .is_some_and(|d| (d - floor_h).abs() < FLOOR_HEIGHT_M))
        })
    };
    let (mut fitted_colour, mut fitted_area) = (DVec3::ZERO, 0usize);
    let min_colour_area = FLOOR_COLOUR_MIN_AREA * grid.len() as f64;
    for k in kept
        .iter_mut()
        .filter(|k| floor_of_stream && (!k.planar || may_be_floor(k.q)))
    {
        let Some(residual) = floor_residual(k) else {
            continue;
        };
        if residual <= config.planarity_gate {
            k.q = floor_q;
            k.planar = true;
            fitted_colour += k.colour * k.area as f64;
            fitted_area += k.area;
        } else if !k.planar
            && k.area as f64 >= min_colour_area
            && floor_colour.is_some_and(|c| c.distance(k.colour) <= FLOOR_COLOUR_MATCH)
            && k.reliable_share(grid) < FLOOR_COLOUR_MAX_RELIABLE
        {
            k.q = floor_q;
            k.planar = true;
        }
    }
    let (gw, gh) = grid.size;
    let mut floor_mask = Raster::filled(gw, gh, false);
    for k in kept.iter().filter(|k| k.planar) {
        if horizontal_below(k.q, up).is_some_and(|d| cam_h - d < FLOOR_HEIGHT_M) {
            for (f, m) in floor_mask.as_mut_slice().iter_mut().zip(k.mask.as_slice()) {
                *f |= *m;
            }
        }
    }
    // The upright plane `line` through a floor line, held to the wall directions where near
    // (its distance then the median of `points` along the held normal; without the stream's
    // floor, the median of the matched pixels of `mask` along either normal), with whether it was
    // held, its line's normal and the median residual to it of the pixels of `mask` (within
    // `bbox`), where that is at most `max_residual`.
    let settle_on_line = |line: DVec3,
                          points: &[DVec3],
                          mask: &Raster<bool>,
                          bbox: [u32; 4],
                          max_residual: f32|
     -> Option<(DVec3, bool, DVec3, f32)> {
        let line_n = line.normalize_or_zero();
        let held_n = manhattan_cam
            .and_then(|axis| manhattan::nearest_axis(line_n, up, axis, manhattan_snap));
        let distance = |n: DVec3| {
            let d = if floor_of_stream {
                contact::median_along(n, points)
            } else {
                // The mask's matched MVS points.
                let matched: Vec<DVec3> = (bbox[1]..bbox[3])
                    .flat_map(|y| (bbox[0]..bbox[2]).map(move |x| (x, y)))
                    .filter(|&(x, y)| *mask.get(x, y) && grid.reliable(x, y))
                    .filter_map(|(x, y)| {
                        let r = grid.ray(x, y);
                        let s = grid.inverse_depth(x, y);
                        (s > 0.0).then(|| r / s)
                    })
                    .collect();
                contact::median_along(n, &matched)
            };
            d.filter(|d| *d > 0.0)
        };
        let q = match held_n {
            None if floor_of_stream => line,
            _ => {
                let n = held_n.unwrap_or(line_n);
                n / distance(n)?
            }
        };
        let mut residuals = Residuals::default();
        for y in bbox[1]..bbox[3] {
            for x in bbox[0]..bbox[2] {
                if *mask.get(x, y)
                    && let Some(r) = grid.residual(q, x, y)
                {
                    residuals.push(r, grid.reliable(x, y));
                }
            }
        }
        residuals
            .median(config.min_reliable_fraction)
            .filter(|r| *r <= max_residual)
            .map(|r| (q, held_n.is_some(), line_n, r))
    };
    // The two walls of a region standing on a floor corner (`contact::corner_on_floor_lines`),
    // each side of the corner's vertical settled on its line within `max_residual`. The
    // vertical's image line does not depend on the floor's height (the contacts scale about
    // the camera with it), so a frame's own floor finds it; the sides' distances then come
    // from their pixels (`settle_on_line`). Seed-7 subset frame 60: its back and side wall,
    // whose pooled MVS normals were 24.7° apart, had merged into one plane before frame 66
    // gave the stream a floor.
    let min_area = (config.min_area * grid.len() as f32) as usize;
    // The pieces of region `k` (none where its contacts meet no corner).
    let split_corner = |k: &Kept, contacts: &[DVec3], max_residual| -> Vec<Kept> {
        let Some(corner) = contact::corner_on_floor_lines(up, contacts) else {
            return Vec::new();
        };
        let settle = |piece: &Raster<bool>, bbox, wall: &contact::CornerWall| {
            let points: Vec<DVec3> = wall.points.iter().map(|&i| contacts[i]).collect();
            settle_on_line(wall.plane, &points, piece, bbox, max_residual)
        };
        split_at_corner(k, &corner, &grid.k, up, min_area, settle)
    };
    let mut corner_pieces: Vec<Kept> = Vec::new();
    for k in kept.iter_mut() {
        let Some(tilt) = tilt(k.q, up) else {
            continue;
        };
        // Not level: a non-planar region is treated as a slanted one (its MVS depth failed).
        let upright = k.planar && tilt < contact::UPRIGHT_DEG.to_radians();
        if !upright && tilt >= (90.0 - LEVEL_DEG).to_radians() {
            continue;
        }
        // Standing on the floor counts the floor seen beside a region too; its floor line
        // comes only from where the floor lies below it (`contact::floor_contacts_below`).
        k.on_floor = floor_of_stream
            && contact::floor_contacts(&k.mask, k.bbox, &floor_mask, &grid.k, floor_q).len()
                >= FACE_MIN_FLOOR_CONTACTS;
        let contacts =
            contact::floor_contacts_below(&k.mask, k.bbox, &floor_mask, &grid.k, floor_q, up);
        // The upright plane of the line the region stands on, held to the wall directions
        // where near, with whether it was held, its line's normal and its pixels' median
        // residual to it; `None` where their MVS depth disagrees even roughly (an occlusion
        // edge: the floor seen far behind the region).
        let on_floor_line = |k: &Kept, max_residual: f32| {
            let line = contact::upright_plane_on_floor_line(up, &contacts)?;
            settle_on_line(line, &contacts, &k.mask, k.bbox, max_residual)
        };
        if !upright && !floor_of_stream {
            continue;
        }
        if !upright {
            // A slanted or non-planar region standing on the floor: plane MVS failed on it (a
            // blank or far wall), and the line it stands on gives its plane.
            // A blank region's matched pixels lie on its outline, where they take the depth of
            // whatever occludes it (a lamp globe before a white wall): they cannot refute its
            // line.
            let max_residual = if k.reliable_share(grid) < BLANK_MAX_RELIABLE {
                f32::INFINITY
            } else {
                SLANTED_MAX_RESIDUAL
            };
            // Where it stands on two lines that meet (two walls of a corner, or two faces of
            // a box, of one colour) and both sides settle on theirs, each side of the
            // corner's vertical takes its line, before one line for the whole region: once
            // floor contacts bridge one-pixel strips (`contact::FLOOR_CONTACT_MAX_GAP`), one
            // line took most contacts of a white corner (seed 5, frame 285: stitched AbsRel
            // 0.014 → 0.29 with the line first).
            let pieces = split_corner(k, &contacts, SLANTED_MAX_RESIDUAL);
            if pieces.len() == 2 {
                corner_pieces.extend(pieces);
                k.planar = false;
            } else if let Some((q, held, line_n, line_residual)) = on_floor_line(k, max_residual) {
                // A strip of floor beside the floor region (shaded apart from it) meets the
                // floor along a line too: where its pixels fit the floor at least as well as
                // the upright plane of that line, it is floor. Seed-7 room, frames 159–201: a
                // floor strip along a wall had been fused into a false 0.73 m² upright plane
                // (four 300-frame rooms: map precision 1.0 / 1.0 / 1.0 / 0.917 → 1.0 on all
                // four; 100-frame subsets the same but for seed-3 AP@0.2 m 0.639 → 0.638).
                if floor_residual(k).is_some_and(|r| r <= line_residual) {
                    k.q = floor_q;
                } else {
                    k.q = q;
                    k.held = held;
                    k.contact_normal = Some(line_n);
                }
                k.planar = true;
            } else {
                corner_pieces.extend(pieces);
            }
            continue;
        }
        // An upright plane standing on a corner: two blank walls of one colour pooled into
        // one plane between them (their few matched pixels fit it). Split where both sides
        // fit their lines as an upright plane must (`TURNED_MAX_RESIDUAL`). Seed 5, frames
        // 240–299: AP 0.643 → 0.657, AP@0.2 m 0.432 → 0.468, stitched AbsRel 0.060 → 0.056.
        let pieces = split_corner(k, &contacts, TURNED_MAX_RESIDUAL);
        if pieces.len() == 2 {
            corner_pieces.extend(pieces);
            k.planar = false;
            continue;
        }
        if !floor_of_stream {
            continue;
        }
        let refit = contact::refit_on_floor(k.q, up, &contacts);
        // An upright plane off the wall directions whose contact line turns it further than a
        // refit may: plane MVS turned its azimuth (seed-5 far walls 30–35° off).
        let turned = if !k.held && refit.is_none_or(|f| f.line.is_none()) {
            on_floor_line(k, TURNED_MAX_RESIDUAL).filter(|(_, _, line_n, _)| {
                line_n.dot(k.q.normalize_or_zero()).abs() > TURNED_MAX_DEG.to_radians().cos()
            })
        } else {
            None
        };
        if let Some((q, held, line_n, _)) = turned {
            k.q = q;
            k.held = held;
            k.contact_normal = Some(line_n);
        } else if let Some(f) = refit {
            k.contact_normal = f.line.and_then(|l| l.try_normalize());
            // A plane held to the wall directions keeps its normal; only its distance
            // moves.
            k.q = match (k.held, f.line) {
                (false, Some(line)) => line,
                _ => f.distance_only,
            };
        }
    }
    kept.extend(corner_pieces);
    // An upright plane rises from the floor: one whose pixels meet it mostly below the floor
    // (a strip of floor given an upright plane) is no surface.
    let upright = |q: DVec3| tilt(q, up).is_some_and(|t| t < contact::UPRIGHT_DEG.to_radians());
    for k in kept
        .iter_mut()
        .filter(|k| floor_of_stream && k.planar && upright(k.q))
    {
        let heights = k.points_on_plane(&grid.k).map(|p| up.dot(p) + floor_h);
        if median(heights.collect()).is_none_or(|h| h < UPRIGHT_MIN_HEIGHT_M) {
            k.planar = false;
        }
    }
    (fitted_area > 0).then(|| fitted_colour / fitted_area as f64)
}

/// The pieces of region `k` on either side of the vertical through `corner` (in the image of the
/// grid camera `k_grid`; `up` the camera-frame world up), each on the side where its wall's
/// contact points lie, with at least `min_area` pixels, and settled on its wall by `settle(piece
/// mask, piece box, wall)` → (plane, held, line normal, residual); `None` drops the piece (its
/// pixels disagree with the wall).
fn split_at_corner(
    k: &Kept,
    corner: &contact::FloorCorner,
    k_grid: &Intrinsics,
    up: DVec3,
    min_area: usize,
    settle: impl Fn(&Raster<bool>, [u32; 4], &contact::CornerWall) -> Option<(DVec3, bool, DVec3, f32)>,
) -> Vec<Kept> {
    let (Some(p0), Some(p1)) = (
        k_grid.project(corner.corner),
        k_grid.project(corner.corner + up.normalize_or_zero()),
    ) else {
        return Vec::new();
    };
    // Which side of the image line p0 → p1 a grid point lies on.
    let side = |(x, y): (f64, f64)| (p1.0 - p0.0) * (y - p0.1) - (p1.1 - p0.1) * (x - p0.0) > 0.0;
    let wall_sides: Vec<Option<bool>> = corner
        .walls
        .iter()
        .map(|w| k_grid.project(w.centre).map(side))
        .collect();
    let (Some(a), Some(b)) = (wall_sides[0], wall_sides[1]) else {
        return Vec::new();
    };
    if a == b {
        return Vec::new();
    }
    let (w, h) = k.mask.size();
    let mut pieces = Vec::new();
    for (wall, wall_side) in corner.walls.iter().zip([a, b]) {
        let mut mask = Raster::filled(w, h, false);
        let mut bbox = [u32::MAX, u32::MAX, 0, 0];
        let mut area = 0;
        for y in k.bbox[1]..k.bbox[3] {
            for x in k.bbox[0]..k.bbox[2] {
                if *k.mask.get(x, y) && side((f64::from(x), f64::from(y))) == wall_side {
                    *mask.get_mut(x, y) = true;
                    bbox = [
                        bbox[0].min(x),
                        bbox[1].min(y),
                        bbox[2].max(x + 1),
                        bbox[3].max(y + 1),
                    ];
                    area += 1;
                }
            }
        }
        if area < min_area.max(1) {
            continue;
        }
        if let Some((q, held, line_n, residual)) = settle(&mask, bbox, wall) {
            pieces.push(Kept {
                planar: true,
                q,
                held,
                contact_normal: Some(line_n),
                on_floor: true,
                mask,
                residual,
                area,
                colour: k.colour,
                bbox,
            });
        }
    }
    pieces
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_region_on_a_corner_is_cut_along_the_corner_vertical_into_its_two_walls() {
        // A level camera 1.5 m above the floor, a 40 × 30 grid; the corner of a back wall z = 4
        // and a side wall x = 0.5 (camera frame) projects to column 23.25.
        let k = Intrinsics::new(30.0, 30.0, 19.5, 14.5, 40, 30).unwrap();
        let up = DVec3::new(0.0, -1.0, 0.0);
        let wall = |plane: DVec3, centre: DVec3| contact::CornerWall {
            plane,
            centre,
            points: Vec::new(),
        };
        let corner = contact::FloorCorner {
            corner: DVec3::new(0.5, 1.5, 4.0),
            walls: [
                wall(DVec3::new(0.0, 0.0, 0.25), DVec3::new(-0.75, 1.5, 4.0)),
                wall(DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.5, 1.5, 3.25)),
            ],
        };
        let region = Kept {
            planar: false,
            q: DVec3::new(0.3, 0.0, 0.2),
            held: false,
            contact_normal: None,
            on_floor: true,
            mask: Raster::filled(40, 30, true),
            residual: 0.4,
            area: 1200,
            colour: DVec3::splat(200.0),
            bbox: [0, 0, 40, 30],
        };
        let settle = |_: &Raster<bool>, _: [u32; 4], w: &contact::CornerWall| {
            Some((w.plane, false, w.plane.normalize_or_zero(), 0.01))
        };
        let pieces = split_at_corner(&region, &corner, &k, up, 10, settle);
        assert_eq!(pieces.len(), 2);
        let (back, side) = (&pieces[0], &pieces[1]);
        assert_eq!(back.q, corner.walls[0].plane);
        assert_eq!(side.q, corner.walls[1].plane);
        assert_eq!((back.area, back.bbox), (24 * 30, [0, 0, 24, 30]));
        assert_eq!((side.area, side.bbox), (16 * 30, [24, 0, 40, 30]));
        assert!(back.planar && side.planar);
        // A piece whose pixels disagree with its wall is dropped; one below the area floor too.
        let refuse_side = |m: &Raster<bool>, b: [u32; 4], w: &contact::CornerWall| {
            (w.plane.x == 0.0).then(|| settle(m, b, w)).flatten()
        };
        assert_eq!(
            split_at_corner(&region, &corner, &k, up, 10, refuse_side).len(),
            1
        );
        assert_eq!(
            split_at_corner(&region, &corner, &k, up, 600, settle).len(),
            1
        );
        // Both walls' contacts on one side of the vertical: no cut.
        let mut same_side = corner.clone();
        same_side.walls[1].centre = DVec3::new(-0.5, 1.5, 3.0);
        assert!(split_at_corner(&region, &same_side, &k, up, 10, settle).is_empty());
    }
}
