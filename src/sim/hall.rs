//! A large warehouse hall for measuring speed at scale (`maps/hall`).
//!
//! 90 m × 64 m of open floor under one roof: pillars every 13.5 m in the open zones, six
//! double-sided shelving rows (pallet racks with uprights every 3 m and loads of random depth
//! in most bays, so an aisle shows structure every few metres), a cross aisle splitting the
//! racks, a block of offices in the north-east corner and pallets staged in the south. With a
//! 50 m laser most scans see walls and racks tens of metres away: the work per scan of a
//! grid-based filter is set by the range, not by the structure (issue 12).

use super::world::{blank_world, draw_rect_walls, draw_wall, fill_rect, WALL_M};
use crate::export::{CellState, OccupancyImage};
use crate::geometry::Point2;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Width (x) and depth (y) of the hall, metres.
const HALL_M: (f64, f64) = (90.0, 64.0);
/// Centre lines (y) of the six shelving rows, metres.
const RACK_ROWS_Y: [f64; 6] = [17.0, 23.0, 29.0, 35.0, 41.0, 47.0];
/// The two x-spans of every shelving row (the cross aisle lies between them), metres.
const RACK_SPANS_X: [(f64, f64); 2] = [(12.0, 42.0), (48.0, 78.0)];
/// Half the depth of a double-sided rack, metres.
const RACK_HALF_DEPTH_M: f64 = 0.6;
/// Bay width of the racks (distance between uprights), metres.
const BAY_M: f64 = 3.0;
/// Pillars (0.5 m square) in the open zones south and north of the racks.
const PILLAR_XS: [f64; 6] = [13.5, 27.0, 40.5, 54.0, 67.5, 81.0];
const PILLAR_YS: [f64; 2] = [10.0, 56.0];

const fn p(x: f64, y: f64) -> Point2 {
    Point2::new(x, y)
}

/// The hall (see the module docs). It spans `[0, 90] × [0, 64]` m; the image adds 1 m of
/// `Unknown` margin. Deterministic: the rack loads and pallets are drawn from a fixed seed.
pub fn hall_world() -> OccupancyImage {
    let (w, h) = HALL_M;
    let mut img = blank_world(w, h, 1.0);
    fill_rect(&mut img, p(0.0, 0.0), p(w, h), CellState::Free);
    draw_rect_walls(&mut img, p(0.0, 0.0), p(w, h));
    let mut rng = Pcg64Mcg::seed_from_u64(0x4a11);
    wall_pilasters(&mut img);
    for &yc in &RACK_ROWS_Y {
        for &(x0, x1) in &RACK_SPANS_X {
            rack(&mut img, &mut rng, yc, x0, x1);
        }
    }
    for &x in &PILLAR_XS {
        for &y in &PILLAR_YS {
            fill_rect(
                &mut img,
                p(x - 0.25, y - 0.25),
                p(x + 0.25, y + 0.25),
                occ(),
            );
        }
    }
    offices(&mut img);
    // Pallets staged between the south pillars and the first rack.
    let mut x = 14.0;
    while x < 76.0 {
        if rng.gen_bool(0.7) {
            let len = [1.2, 2.4, 3.6][rng.gen_range(0..3)];
            fill_rect(&mut img, p(x, 12.8), p(x + len, 13.8), occ());
            x += len;
        }
        x += 1.8;
    }
    img
}

/// The route of [`hall_world`], about 900 m in three laps from the south-west corner: once
/// round the perimeter aisles anticlockwise, a serpentine through every second rack aisle and
/// back down the cross aisle, and round the perimeter clockwise, ending past the start.
pub fn hall_route() -> Vec<Point2> {
    vec![
        // Lap 1: the perimeter, anticlockwise.
        p(6.0, 8.0),
        p(6.0, 5.0),
        p(84.0, 5.0),
        p(84.0, 51.0),
        p(6.0, 51.0),
        p(6.0, 5.0),
        // Lap 2: aisles y = 20, 32, 44, then the cross aisle south.
        p(6.0, 20.0),
        p(84.0, 20.0),
        p(84.0, 32.0),
        p(6.0, 32.0),
        p(6.0, 44.0),
        p(84.0, 44.0),
        p(84.0, 51.0),
        p(45.0, 51.0),
        p(45.0, 5.0),
        p(6.0, 5.0),
        // Lap 3: the perimeter, clockwise.
        p(6.0, 51.0),
        p(84.0, 51.0),
        p(84.0, 5.0),
        p(6.0, 5.0),
        p(6.0, 12.0),
    ]
}

fn occ() -> CellState {
    CellState::Occupied
}

/// Pilasters (0.4 m wide, 0.2 m deep) on the inside of the outer walls every 6 m.
fn wall_pilasters(img: &mut OccupancyImage) {
    let (w, h) = HALL_M;
    let mut x = 3.0;
    while x < w - 1.0 {
        fill_rect(img, p(x - 0.2, 0.0), p(x + 0.2, 0.25), occ());
        fill_rect(img, p(x - 0.2, h - 0.25), p(x + 0.2, h), occ());
        x += 6.0;
    }
    let mut y = 3.0;
    while y < h - 1.0 {
        fill_rect(img, p(0.0, y - 0.2), p(0.25, y + 0.2), occ());
        fill_rect(img, p(w - 0.25, y - 0.2), p(w, y + 0.2), occ());
        y += 6.0;
    }
}

/// A double-sided pallet rack along x from `x0` to `x1`, centred on `yc`: a back panel,
/// uprights every [`BAY_M`] across the whole depth, and in 80 % of the bays on each side a
/// load reaching 0.35–0.55 m out from the back panel.
fn rack(img: &mut OccupancyImage, rng: &mut Pcg64Mcg, yc: f64, x0: f64, x1: f64) {
    let d = RACK_HALF_DEPTH_M;
    fill_rect(img, p(x0, yc - 0.05), p(x1, yc + 0.05), occ());
    let mut x = x0;
    while x <= x1 + 1e-9 {
        let (a, b) = ((x - 0.05).max(x0), (x + 0.05).min(x1));
        fill_rect(img, p(a, yc - d), p(b, yc + d), occ());
        if x + BAY_M <= x1 + 1e-9 {
            for side in [-1.0, 1.0] {
                if rng.gen_bool(0.8) {
                    let depth = 0.35 + 0.05 * rng.gen_range(0..=4) as f64;
                    let (ya, yb) = (yc, yc + side * depth);
                    fill_rect(
                        img,
                        p(x + 0.15, ya.min(yb)),
                        p(x + BAY_M - 0.15, ya.max(yb)),
                        occ(),
                    );
                }
            }
        }
        x += BAY_M;
    }
}

/// Offices in the north-east corner: a 24 m × 6 m block with three rooms, a door each.
fn offices(img: &mut OccupancyImage) {
    let (w, h) = HALL_M;
    let (x0, y0) = (w - 24.0, h - 6.0);
    draw_rect_walls(img, p(x0, y0), p(w, h));
    for x in [x0 + 8.0, x0 + 16.0] {
        draw_wall(img, p(x, y0), p(x, h), WALL_M);
    }
    for door in [x0 + 4.0, x0 + 12.0, x0 + 20.0] {
        fill_rect(
            img,
            p(door - 0.5, y0 - 0.15),
            p(door + 0.5, y0 + 0.15),
            CellState::Free,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{follow_route, MotionConfig, Route};

    #[test]
    fn hall_is_at_least_80_by_60_m_with_racks_and_pillars() {
        let img = hall_world();
        assert!(img.width as f64 * img.resolution_m >= 80.0);
        assert!(img.height as f64 * img.resolution_m >= 60.0);
        assert_eq!(img.state_at(40.5, 10.0), CellState::Occupied, "a pillar");
        assert_eq!(
            img.state_at(20.0, 17.0),
            CellState::Occupied,
            "a back panel"
        );
        assert_eq!(img.state_at(45.0, 17.0), CellState::Free, "the cross aisle");
        assert_eq!(img.state_at(-0.5, 30.0), CellState::Unknown, "outside");
    }

    #[test]
    fn hall_route_runs_three_laps_on_free_floor_clear_of_everything() {
        let img = hall_world();
        let route = Route::new(hall_route()).unwrap();
        assert!(route.length_m() > 800.0, "{}", route.length_m());
        let poses = follow_route(&route, &MotionConfig::default());
        for (k, q) in poses.iter().enumerate().step_by(5) {
            for (dx, dy) in [(0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5)] {
                assert_eq!(
                    img.state_at(q.x + dx, q.y + dy),
                    CellState::Free,
                    "pose {k} at ({:.2}, {:.2})",
                    q.x,
                    q.y
                );
            }
        }
    }

    #[test]
    fn hall_is_deterministic() {
        assert_eq!(hall_world(), hall_world());
    }
}
