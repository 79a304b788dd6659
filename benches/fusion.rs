//! Fusion speed: one frame of observations integrated into maps of 12 to 12 000 planes, and the
//! visibility check of one 640×480 depth map against them (budget for both: 2 ms with 1000 planes,
//! flat as the map grows); the boundary + mesh of one large plane.
//! Run with `cargo bench --bench fusion`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use glam::{DVec2, DVec3};
use planemvs::PlaneClass;
use planemvs::fusion::{DepthView, FusionConfig, PlaneBasis, PlaneMap, PlaneObservation};
use planemvs::geometry::{Intrinsics, Pose, WorldPlane};
use planemvs::raster::Raster;
use std::hint::black_box;

/// A `size`-metre square patch of points every 2.5 cm on the plane through `centre` with `normal`.
fn patch(
    frame_id: u64,
    normal: DVec3,
    centre: DVec3,
    size: f64,
    camera: DVec3,
) -> PlaneObservation {
    let basis = PlaneBasis::new(normal, centre);
    let n = (size / 0.025) as usize;
    let points: Vec<DVec3> = (0..n)
        .flat_map(|j| (0..n).map(move |i| (i, j)))
        .map(|(i, j)| {
            basis.to_3d(DVec2::new(
                i as f64 * 0.025 - size / 2.0,
                j as f64 * 0.025 - size / 2.0,
            ))
        })
        .collect();
    PlaneObservation {
        frame_id,
        timestamp_ns: frame_id as i64 * 33_333_333,
        plane: WorldPlane::new(normal, -normal.dot(centre)).expect("unit normal"),
        class: PlaneClass::Wall,
        score: 0.8,
        colour: [128.0; 3],
        weights: vec![1.0; points.len()],
        points,
        median_depth_m: 2.5,
        normal_sigma_rad: 0.0,
        camera,
        up: Some(DVec3::Z),
        wall_axis: None,
    }
}

/// The six faces of an axis-aligned room, as normals.
const AXES: [DVec3; 6] = [
    DVec3::X,
    DVec3::NEG_X,
    DVec3::Y,
    DVec3::NEG_Y,
    DVec3::Z,
    DVec3::NEG_Z,
];

/// A map of `planes` confirmed 2 m planes: rooms of 6 planes side by side, 10 m apart.
fn map_with(planes: usize) -> PlaneMap {
    let mut map = PlaneMap::new(FusionConfig::default());
    assert!(FusionConfig::default().confirm_observations <= 6);
    let obs: Vec<PlaneObservation> = (0..planes)
        .map(|k| {
            let room = (k / 6) as f64;
            let n = AXES[k % 6];
            let centre = DVec3::new(room * 10.0, 0.0, 0.0) - n * 2.0;
            patch(0, n, centre, 2.0, DVec3::new(room * 10.0, 0.0, 0.0))
        })
        .collect();
    // Six sightings from cameras 1 m apart in all: every plane is confirmed (and never expires).
    for f in 0..6u64 {
        let moved: Vec<PlaneObservation> = obs
            .iter()
            .map(|o| PlaneObservation {
                frame_id: f,
                camera: o.camera + DVec3::new(0.0, 0.2 * f as f64, 0.0),
                ..o.clone()
            })
            .collect();
        map.integrate(&moved);
    }
    assert_eq!(map.confirmed().count(), planes);
    map
}

fn fusion(c: &mut Criterion) {
    let mut group = c.benchmark_group("fusion");
    // One frame: 15 observations of 1 m² (1600 points each, ≈ a 160×120 detector grid) in room 0,
    // on its walls and floor, plus a few new surfaces.
    let frame: Vec<PlaneObservation> = (0..15)
        .map(|k| {
            let n = AXES[k % 6];
            let shift = (k / 6) as f64 * 0.4;
            let centre = -n * 2.0 + n.cross(DVec3::new(0.3, 0.5, 0.7)).normalize_or_zero() * shift;
            patch(10, n, centre, 1.0, DVec3::ZERO)
        })
        .collect();
    // The frame's measured depth for the visibility check: a 640×480 camera at the centre of room 0
    // looking along +y, every pixel 2 m away (on the wall it faces).
    let k = Intrinsics::new(577.0, 577.0, 319.5, 239.5, 640, 480).expect("intrinsics");
    let pose = Pose::new(
        glam::DMat3::from_cols(DVec3::X, DVec3::NEG_Z, DVec3::Y),
        DVec3::ZERO,
    )
    .expect("pose");
    let depth = Raster::filled(640, 480, 2.0f32);
    let view = DepthView {
        world_from_cam: &pose,
        intrinsics: &k,
        depth: &depth,
    };
    for planes in [12usize, 120, 1200, 12_000] {
        let mut map = map_with(planes);
        group.bench_with_input(
            BenchmarkId::new("integrate_frame", planes),
            &planes,
            |b, _| b.iter(|| black_box(map.integrate(&frame))),
        );
        group.bench_with_input(
            BenchmarkId::new("visibility_check", planes),
            &planes,
            |b, _| b.iter(|| black_box(map.check_visibility(&view))),
        );
    }
    // Boundary polygons + mesh of one 4 m × 3 m wall on 5 cm cells.
    let mut map = PlaneMap::new(FusionConfig::default());
    for f in 0..6u64 {
        map.integrate(&[patch(
            f,
            DVec3::NEG_Y,
            DVec3::new(0.0, 2.0, 0.0),
            3.5,
            DVec3::new(0.2 * f as f64, 0.0, 0.0),
        )]);
    }
    let wall = map.planes().next().expect("one plane").clone();
    let config = *map.config();
    group.bench_function("snapshot_wall_12m2", |b| {
        b.iter(|| black_box(wall.snapshot(&config, wall.voted_class())))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = fusion
}
criterion_main!(benches);
