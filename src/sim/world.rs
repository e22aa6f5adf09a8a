//! Deterministic procedural buildings for the simulator, with their default routes.
//!
//! Worlds are [`OccupancyImage`]s at 0.05 m: walls are `Occupied` (0.12 m drawn, which
//! rasterises to 2 cells on the 0.05 m grid lines used here), rooms and corridors `Free`, and
//! everything outside the building (and the closed courtyard of the loop building) `Unknown`,
//! as a real map of the building would show it. Both buildings are a corridor ring 2 m wide
//! with rooms on both sides; every corridor wall has door openings, shallow pilasters and (in
//! the loop building) niches every few metres, so a scan anywhere in a corridor sees
//! structure along the corridor as well as across it.

use crate::export::{CellState, OccupancyImage};
use crate::geometry::Point2;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Cell size of the worlds, metres.
pub(crate) const RESOLUTION_M: f64 = 0.05;
/// Drawn wall thickness, metres (2 cells on grid lines, 3 on cell centres).
pub(crate) const WALL_M: f64 = 0.12;
const DOOR_M: f64 = 1.0;
const NICHE_OPENING_M: f64 = 1.4;
const NICHE_DEPTH_M: f64 = 0.6;
const PILASTER_WIDTH_M: f64 = 0.3;
const PILASTER_DEPTH_M: f64 = 0.15;

const fn p(x: f64, y: f64) -> Point2 {
    Point2::new(x, y)
}

/// Rounds to the world's cell grid so every edge lies on a cell boundary.
fn snap(v: f64) -> f64 {
    (v / RESOLUTION_M).round() * RESOLUTION_M
}

/// An all-`Unknown` image covering `[-margin, width + margin] × [-margin, height + margin]`.
pub(crate) fn blank_world(width_m: f64, height_m: f64, margin_m: f64) -> OccupancyImage {
    let cols = ((width_m + 2.0 * margin_m) / RESOLUTION_M).round() as usize;
    let rows = ((height_m + 2.0 * margin_m) / RESOLUTION_M).round() as usize;
    OccupancyImage::new(
        cols,
        rows,
        RESOLUTION_M,
        -margin_m,
        -margin_m,
        CellState::Unknown,
    )
}

/// Sets every cell whose centre lies strictly inside the rectangle centred at `centre`
/// with half-sizes `half_along` along the unit vector `along` and `half_across` across it.
pub(crate) fn fill_oriented_rect(
    img: &mut OccupancyImage,
    centre: Point2,
    along: Point2,
    half_along: f64,
    half_across: f64,
    state: CellState,
) {
    let across = p(-along.y, along.x);
    let ext_x = (along.x * half_along).abs() + (across.x * half_across).abs();
    let ext_y = (along.y * half_along).abs() + (across.y * half_across).abs();
    let (c0, r0) = img.cell_of(centre.x - ext_x, centre.y - ext_y);
    let (c1, r1) = img.cell_of(centre.x + ext_x, centre.y + ext_y);
    let (c0, r0) = (c0.max(0), r0.max(0));
    let (c1, r1) = (c1.min(img.width as i64 - 1), r1.min(img.height as i64 - 1));
    for row in r0..=r1 {
        for col in c0..=c1 {
            let (x, y) = img.cell_center(col, row);
            let (dx, dy) = (x - centre.x, y - centre.y);
            let a = dx * along.x + dy * along.y;
            let c = dx * across.x + dy * across.y;
            if a.abs() < half_along && c.abs() < half_across {
                img.set(col, row, state);
            }
        }
    }
}

/// Sets every cell whose centre lies strictly inside the axis-aligned box `[min, max]`.
pub(crate) fn fill_rect(img: &mut OccupancyImage, min: Point2, max: Point2, state: CellState) {
    let centre = p(0.5 * (min.x + max.x), 0.5 * (min.y + max.y));
    let (hx, hy) = (0.5 * (max.x - min.x).abs(), 0.5 * (max.y - min.y).abs());
    fill_oriented_rect(img, centre, p(1.0, 0.0), hx, hy, state);
}

/// Draws a straight wall `thickness_m` thick from `from` to `to`, extended by half the
/// thickness at both ends so walls meeting at a corner join.
pub(crate) fn draw_wall(img: &mut OccupancyImage, from: Point2, to: Point2, thickness_m: f64) {
    let len = (to.x - from.x).hypot(to.y - from.y);
    let along = if len > 0.0 {
        p((to.x - from.x) / len, (to.y - from.y) / len)
    } else {
        p(1.0, 0.0)
    };
    let centre = p(0.5 * (from.x + to.x), 0.5 * (from.y + to.y));
    let half = 0.5 * thickness_m;
    fill_oriented_rect(
        img,
        centre,
        along,
        0.5 * len + half,
        half,
        CellState::Occupied,
    );
}

/// Draws the four walls of the axis-aligned rectangle `[min, max]`.
pub(crate) fn draw_rect_walls(img: &mut OccupancyImage, min: Point2, max: Point2) {
    let corners = [min, p(max.x, min.y), max, p(min.x, max.y)];
    for i in 0..4 {
        draw_wall(img, corners[i], corners[(i + 1) % 4], WALL_M);
    }
}

/// A wall line with rooms on one side (`normal` points into the rooms, `depth_m` deep), the
/// corridor on the other. Positions along it are `s` metres from `from`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Row {
    pub(crate) from: Point2,
    pub(crate) to: Point2,
    pub(crate) normal: Point2,
    pub(crate) depth_m: f64,
}

impl Row {
    fn len(&self) -> f64 {
        (self.to.x - self.from.x).hypot(self.to.y - self.from.y)
    }

    fn along(&self) -> Point2 {
        let l = self.len();
        p((self.to.x - self.from.x) / l, (self.to.y - self.from.y) / l)
    }

    /// The point `s` along the line and `across` into the rooms.
    fn at(&self, s: f64, across: f64) -> Point2 {
        let u = self.along();
        p(
            self.from.x + u.x * s + self.normal.x * across,
            self.from.y + u.y * s + self.normal.y * across,
        )
    }

    /// A wall across the rooms' depth at `s`, separating two rooms.
    fn partition(&self, img: &mut OccupancyImage, s: f64) {
        draw_wall(img, self.at(s, 0.0), self.at(s, self.depth_m), WALL_M);
    }

    /// An opening `width_m` wide in the line wall, centred at `s`.
    fn opening(&self, img: &mut OccupancyImage, s: f64, width_m: f64) {
        let half_across = 0.5 * WALL_M + RESOLUTION_M;
        fill_oriented_rect(
            img,
            self.at(s, 0.0),
            self.along(),
            0.5 * width_m,
            half_across,
            CellState::Free,
        );
    }

    /// A door into the room at `s`; returns the opening for [`Row::pilasters`].
    fn door(&self, img: &mut OccupancyImage, s: f64) -> (Point2, f64) {
        self.opening(img, s, DOOR_M);
        (self.at(s, 0.0), 0.5 * DOOR_M)
    }

    /// A shallow recess in the corridor wall at `s`, boxed off from the room behind it.
    fn niche(&self, img: &mut OccupancyImage, s: f64) -> (Point2, f64) {
        // Side walls on the grid lines just outside the opening (their 2 cells then start
        // exactly at the opening's edge).
        let h = 0.5 * NICHE_OPENING_M + RESOLUTION_M;
        let back = NICHE_DEPTH_M + 0.5 * WALL_M;
        draw_wall(img, self.at(s - h, 0.0), self.at(s - h, back), WALL_M);
        draw_wall(img, self.at(s + h, 0.0), self.at(s + h, back), WALL_M);
        draw_wall(img, self.at(s - h, back), self.at(s + h, back), WALL_M);
        self.opening(img, s, NICHE_OPENING_M);
        (self.at(s, 0.0), h)
    }

    /// Shallow pilasters on the corridor side of the line within `[s0, s1]`, every 1.5–3 m,
    /// kept 0.6 m clear of every opening (`(centre, half width)`).
    fn pilasters(
        &self,
        img: &mut OccupancyImage,
        rng: &mut Pcg64Mcg,
        (s0, s1): (f64, f64),
        openings: &[(Point2, f64)],
    ) {
        let reach = 0.5 * WALL_M + PILASTER_DEPTH_M;
        let mut s = s0 + rng.gen_range(0.8..2.0);
        while s < s1 - 0.8 {
            let sq = snap(s);
            let c = self.at(sq, 0.0);
            let clear = openings
                .iter()
                .all(|&(o, h)| (o.x - c.x).hypot(o.y - c.y) > h + 0.6);
            if clear {
                let centre = self.at(sq, -0.5 * reach);
                let half = 0.5 * PILASTER_WIDTH_M;
                fill_oriented_rect(
                    img,
                    centre,
                    self.along(),
                    half,
                    0.5 * reach,
                    CellState::Occupied,
                );
            }
            s += rng.gen_range(1.5..3.0);
        }
    }

    /// Rooms along the whole line with random widths, one door each (within `door_span`,
    /// the part of the line facing the corridor), furniture against the far wall and, if
    /// `with_niches`, a niche in about half of them. Returns the openings.
    fn random_rooms(
        &self,
        img: &mut OccupancyImage,
        rng: &mut Pcg64Mcg,
        (span0, span1): (f64, f64),
        with_niches: bool,
    ) -> Vec<(Point2, f64)> {
        let len = self.len();
        let mut bounds = vec![0.0];
        let mut s = 0.0f64;
        loop {
            let mut w: f64 = rng.gen_range(4.5..8.0);
            if s == 0.0 {
                w = w.max(span0 + 2.0);
            }
            let next = snap(s + w);
            if next > len - 4.5 || next > span1 - 2.0 {
                break;
            }
            self.partition(img, next);
            bounds.push(next);
            s = next;
        }
        bounds.push(len);
        let mut openings = Vec::new();
        for room in bounds.windows(2) {
            let (r0, r1) = (room[0], room[1]);
            let (lo, hi) = (r0.max(span0) + 0.8, r1.min(span1) - 0.8);
            if lo > hi {
                continue;
            }
            let door = snap(rng.gen_range(lo..=hi));
            openings.push(self.door(img, door));
            // A niche on the roomier side of the door, clear of it and of the partitions.
            let (n0, n1) = (lo.max(r0 + 1.3), hi.min(r1 - 1.3));
            let (left, right) = ((n0, door - 1.9), (door + 1.9, n1));
            let (a, b) = if left.1 - left.0 > right.1 - right.0 {
                left
            } else {
                right
            };
            if with_niches && a <= b && rng.gen_bool(0.6) {
                let niche = snap(rng.gen_range(a..=b));
                openings.push(self.niche(img, niche));
            }
            if rng.gen_bool(0.8) {
                let w = rng.gen_range(0.6..2.0f64).min(r1 - r0 - 1.0);
                let d = rng.gen_range(0.5..1.0);
                let a = snap(rng.gen_range(r0 + 0.4..=(r1 - 0.4 - w).max(r0 + 0.4)));
                let far = self.depth_m - 0.2;
                let c0 = self.at(a, far - snap(d));
                let c1 = self.at(a + snap(w), far);
                fill_rect(img, c0, c1, CellState::Occupied);
            }
        }
        openings
    }
}

/// An Intel-like office, about 30 m × 30 m: a 2 m corridor ring around an inner block of two
/// rooms and a pillared hall, with rooms between the ring and the outer walls. The building
/// spans `[0, 30] × [0, 30]` m; the image adds 1 m of `Unknown` margin.
pub fn office_world() -> OccupancyImage {
    let mut img = blank_world(30.0, 30.0, 1.0);
    fill_rect(&mut img, p(0.0, 0.0), p(30.0, 30.0), CellState::Free);
    draw_rect_walls(&mut img, p(0.0, 0.0), p(30.0, 30.0));
    // The corridor: its outer edge lines run through the whole building.
    draw_wall(&mut img, p(0.0, 5.5), p(30.0, 5.5), WALL_M);
    draw_wall(&mut img, p(0.0, 24.5), p(30.0, 24.5), WALL_M);
    draw_wall(&mut img, p(5.5, 0.0), p(5.5, 30.0), WALL_M);
    draw_wall(&mut img, p(24.5, 0.0), p(24.5, 30.0), WALL_M);
    draw_rect_walls(&mut img, p(7.5, 7.5), p(22.5, 22.5));
    // Inner block: two rooms in the west half, a hall in the east half.
    draw_wall(&mut img, p(15.0, 7.5), p(15.0, 22.5), WALL_M);
    draw_wall(&mut img, p(7.5, 15.0), p(15.0, 15.0), WALL_M);

    let rows = [
        // (row, partitions, doors) with positions along the row.
        (
            row(p(5.5, 5.5), p(24.5, 5.5), p(0.0, -1.0), 5.5),
            vec![6.0, 12.5],
            vec![3.0, 9.0, 15.5],
        ),
        (
            row(p(24.5, 5.5), p(24.5, 24.5), p(1.0, 0.0), 5.5),
            vec![4.5, 9.0, 14.0],
            vec![2.0, 6.5, 12.0, 16.5],
        ),
        (
            row(p(24.5, 24.5), p(5.5, 24.5), p(0.0, 1.0), 5.5),
            vec![8.0],
            vec![4.0, 13.0],
        ),
        (
            row(p(5.5, 24.5), p(5.5, 5.5), p(-1.0, 0.0), 5.5),
            vec![5.0, 11.0],
            vec![2.5, 8.0, 15.0],
        ),
        (
            row(p(7.5, 7.5), p(22.5, 7.5), p(0.0, 1.0), 7.5),
            vec![],
            vec![3.5],
        ),
        (
            row(p(22.5, 7.5), p(22.5, 22.5), p(-1.0, 0.0), 7.5),
            vec![],
            vec![2.5, 7.5],
        ),
        (
            row(p(22.5, 22.5), p(7.5, 22.5), p(0.0, -1.0), 7.5),
            vec![],
            vec![4.0],
        ),
        (
            row(p(7.5, 22.5), p(7.5, 7.5), p(1.0, 0.0), 7.5),
            vec![],
            vec![3.5, 12.0],
        ),
    ];
    let mut openings = Vec::new();
    for (r, cuts, doors) in &rows {
        for &s in cuts {
            r.partition(&mut img, s);
        }
        for &s in doors {
            openings.push(r.door(&mut img, s));
        }
    }
    // Corner rooms open into a neighbouring room.
    let corner_doors = [
        row(p(5.5, 0.0), p(5.5, 5.5), p(-1.0, 0.0), 0.0),
        row(p(24.5, 5.5), p(30.0, 5.5), p(0.0, -1.0), 0.0),
        row(p(24.5, 24.5), p(30.0, 24.5), p(0.0, 1.0), 0.0),
        row(p(5.5, 24.5), p(5.5, 30.0), p(-1.0, 0.0), 0.0),
    ];
    for r in &corner_doors {
        r.door(&mut img, 2.75);
    }
    let furniture = [
        (6.0, 0.3, 8.0, 1.1),
        (10.6, 1.0, 11.3, 4.0),
        (12.0, 0.3, 13.4, 1.3),
        (16.6, 0.3, 17.7, 0.9),
        (16.3, 2.8, 17.5, 4.2),
        (19.0, 0.3, 21.0, 1.0),
        (22.5, 2.0, 24.0, 3.6),
        (0.5, 0.5, 2.5, 1.5),
        (28.0, 0.5, 29.5, 3.0),
        (28.5, 6.0, 29.6, 8.5),
        (27.0, 10.5, 29.5, 11.5),
        (28.8, 15.0, 29.6, 19.0),
        (26.0, 22.8, 28.0, 24.1),
        (28.0, 27.5, 29.5, 29.5),
        (6.0, 28.9, 9.0, 29.6),
        (13.5, 26.0, 15.5, 27.5),
        (14.0, 29.0, 16.0, 29.6),
        (18.0, 27.0, 20.0, 28.0),
        (22.8, 25.5, 24.0, 29.5),
        (0.5, 25.0, 1.5, 29.0),
        (0.5, 6.5, 1.5, 12.5),
        (2.0, 14.5, 4.0, 15.5),
        (0.4, 20.5, 2.8, 21.5),
        (9.5, 11.0, 12.5, 12.0),
        (13.8, 8.0, 14.6, 10.0),
        (12.0, 16.0, 14.5, 17.0),
        (12.5, 20.5, 14.5, 22.0),
        (8.0, 21.3, 9.5, 22.0),
        // Pillars in the hall.
        (17.3, 11.3, 17.7, 11.7),
        (19.8, 11.3, 20.2, 11.7),
        (17.3, 18.3, 17.7, 18.7),
        (19.8, 18.3, 20.2, 18.7),
    ];
    for (x0, y0, x1, y1) in furniture {
        fill_rect(&mut img, p(x0, y0), p(x1, y1), CellState::Occupied);
    }
    let mut rng = Pcg64Mcg::seed_from_u64(0x0ff1ce);
    for (r, _, _) in &rows {
        r.pilasters(&mut img, &mut rng, (0.0, r.len()), &openings);
    }
    img
}

/// The default office route: once around the corridor ring, visiting a room on the south
/// side, the hall, a room on the north side and the north-west inner room; about 100 m,
/// ending where it started.
pub fn office_route() -> Vec<Point2> {
    vec![
        p(6.5, 13.0),
        p(6.5, 6.5),
        p(14.5, 6.5),
        p(14.5, 3.0),
        p(14.5, 6.5),
        p(23.5, 6.5),
        p(23.5, 15.0),
        p(19.0, 15.0),
        p(23.5, 15.0),
        p(23.5, 23.5),
        p(11.5, 23.5),
        p(11.5, 27.5),
        p(11.5, 23.5),
        p(6.5, 23.5),
        p(6.5, 19.0),
        p(10.5, 19.0),
        p(6.5, 19.0),
        p(6.5, 13.0),
    ]
}

fn row(from: Point2, to: Point2, normal: Point2, depth_m: f64) -> Row {
    Row {
        from,
        to,
        normal,
        depth_m,
    }
}

/// A long building, 71 m × 36 m: a 2 m corridor ring whose centre line is a 60 m × 25 m
/// rectangle (170 m around), rooms of random widths on both sides, niches in the inner
/// corridor walls, and a closed courtyard (`Unknown`) in the middle. Odometry drifts by
/// metres over one lap, and with the bundled log's laser (22 m reach, 2 cm noise, see
/// `maps/loop/sim.toml`) scan matching alone drifts by decimetres: only closing the loop
/// gets the map right. The building spans `[0, 71] × [0, 36]` m; the image adds 1 m of
/// `Unknown` margin.
pub fn loop_world() -> OccupancyImage {
    ring_building(71.0, 36.0, 0x100b)
}

/// A 1 km corridor loop: the [`loop_world`] building stretched to 361 m × 161 m (a 2 m
/// corridor ring whose centre line is a 350 m × 150 m rectangle, 1000 m around), rooms of
/// random widths on both sides, niches in the inner corridor walls, a closed courtyard in
/// the middle. The back end's test world: with odometry drifting 2 % in scale and 0.6°/m in
/// heading, no particle is near the truth when the robot is back, and only a loop closure
/// against the submaps of the start gets the map right (`maps/long_loop`).
pub fn long_loop_world() -> OccupancyImage {
    ring_building(361.0, 161.0, 0x1000_100b)
}

/// The route of [`long_loop_world`] (1020 m): like [`loop_route`], once round the ring and
/// back down the west corridor past the start.
pub fn long_loop_route() -> Vec<Point2> {
    let (w, h) = (361.0, 161.0);
    vec![
        p(5.5, 16.0),
        p(5.5, 5.5),
        p(w - 5.5, 5.5),
        p(w - 5.5, h - 5.5),
        p(5.5, h - 5.5),
        p(5.5, 5.5),
        p(15.0, 5.5),
    ]
}

/// [`long_loop_world`] with the building cut by 45 m of open ground on the west side
/// (`y` from 50 to 95 m, everything west of `x` = 40 m): a parking lot between two wings.
/// Driving south on the last leg, the 30 m laser sees nothing ahead for the first 15 m, and
/// then only the far wing's end wall, so the filter has to dead-reckon across it with the
/// loop's worn odometry (0.6°/m heading drift). Route: [`long_loop_route`]
/// (`maps/open_ground`).
pub fn open_ground_world() -> OccupancyImage {
    let mut img = long_loop_world();
    fill_rect(&mut img, p(-1.0, 50.0), p(40.0, 95.0), CellState::Free);
    img
}

/// [`long_loop_world`] with 120 m of its east corridor stripped plain (`y` from 20 to
/// 140 m): no room, door, niche or pilaster on either side, two straight walls 2 m apart.
/// Driving north along it, the 30 m laser sees nothing ahead over the middle 60 m, so the
/// scans fix the robot's position across the corridor and never along it (the README's
/// "featureless corridors"); the matcher's slide shortens it, and nothing after it can
/// tell. Route: [`long_loop_route`] (`maps/plain_corridor_loop`).
pub fn plain_corridor_loop_world() -> OccupancyImage {
    let (w, y0, y1) = (361.0, 20.0, 140.0);
    let mut img = long_loop_world();
    fill_rect(
        &mut img,
        p(w - 11.5, y0),
        p(w + 1.0, y1),
        CellState::Unknown,
    );
    fill_rect(&mut img, p(w - 6.5, y0), p(w - 4.5, y1), CellState::Free);
    draw_wall(&mut img, p(w - 6.5, y0), p(w - 6.5, y1), WALL_M);
    draw_wall(&mut img, p(w - 4.5, y0), p(w - 4.5, y1), WALL_M);
    img
}

/// A `w` × `h` m building (see [`loop_world`]) with a 2 m corridor ring 4.5 m inside the
/// outer walls; `seed` draws the rooms and pilasters.
fn ring_building(w: f64, h: f64, seed: u64) -> OccupancyImage {
    let mut img = blank_world(w, h, 1.0);
    fill_rect(&mut img, p(0.0, 0.0), p(w, h), CellState::Free);
    fill_rect(
        &mut img,
        p(11.5, 11.5),
        p(w - 11.5, h - 11.5),
        CellState::Unknown,
    );
    draw_rect_walls(&mut img, p(0.0, 0.0), p(w, h));
    draw_wall(&mut img, p(0.0, 4.5), p(w, 4.5), WALL_M);
    draw_wall(&mut img, p(0.0, h - 4.5), p(w, h - 4.5), WALL_M);
    draw_wall(&mut img, p(4.5, 4.5), p(4.5, h - 4.5), WALL_M);
    draw_wall(&mut img, p(w - 4.5, 4.5), p(w - 4.5, h - 4.5), WALL_M);
    draw_rect_walls(&mut img, p(6.5, 6.5), p(w - 6.5, h - 6.5));
    draw_wall(&mut img, p(6.5, 11.5), p(w - 6.5, 11.5), WALL_M);
    draw_wall(&mut img, p(6.5, h - 11.5), p(w - 6.5, h - 11.5), WALL_M);
    draw_wall(&mut img, p(11.5, 11.5), p(11.5, h - 11.5), WALL_M);
    draw_wall(&mut img, p(w - 11.5, 11.5), p(w - 11.5, h - 11.5), WALL_M);

    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    // (rooms row, part of it facing the corridor, niches?)
    let rows = [
        (
            row(p(0.0, 4.5), p(w, 4.5), p(0.0, -1.0), 4.5),
            (4.5, w - 4.5),
            false,
        ),
        (
            row(p(0.0, h - 4.5), p(w, h - 4.5), p(0.0, 1.0), 4.5),
            (4.5, w - 4.5),
            false,
        ),
        (
            row(p(4.5, 4.5), p(4.5, h - 4.5), p(-1.0, 0.0), 4.5),
            (0.0, h - 9.0),
            false,
        ),
        (
            row(p(w - 4.5, 4.5), p(w - 4.5, h - 4.5), p(1.0, 0.0), 4.5),
            (0.0, h - 9.0),
            false,
        ),
        (
            row(p(6.5, 6.5), p(w - 6.5, 6.5), p(0.0, 1.0), 5.0),
            (0.0, w - 13.0),
            true,
        ),
        (
            row(p(6.5, h - 6.5), p(w - 6.5, h - 6.5), p(0.0, -1.0), 5.0),
            (0.0, w - 13.0),
            true,
        ),
        (
            row(p(6.5, 11.5), p(6.5, h - 11.5), p(1.0, 0.0), 5.0),
            (0.0, h - 23.0),
            true,
        ),
        (
            row(p(w - 6.5, 11.5), p(w - 6.5, h - 11.5), p(-1.0, 0.0), 5.0),
            (0.0, h - 23.0),
            true,
        ),
    ];
    let mut openings = Vec::new();
    for (r, span, niches) in &rows {
        openings.extend(r.random_rooms(&mut img, &mut rng, *span, *niches));
    }
    // Pilasters along the eight corridor faces.
    let faces = [
        row(p(4.5, 4.5), p(w - 4.5, 4.5), p(0.0, -1.0), 0.0),
        row(p(4.5, h - 4.5), p(w - 4.5, h - 4.5), p(0.0, 1.0), 0.0),
        row(p(4.5, 4.5), p(4.5, h - 4.5), p(-1.0, 0.0), 0.0),
        row(p(w - 4.5, 4.5), p(w - 4.5, h - 4.5), p(1.0, 0.0), 0.0),
        row(p(6.5, 6.5), p(w - 6.5, 6.5), p(0.0, 1.0), 0.0),
        row(p(6.5, h - 6.5), p(w - 6.5, h - 6.5), p(0.0, -1.0), 0.0),
        row(p(6.5, 6.5), p(6.5, h - 6.5), p(1.0, 0.0), 0.0),
        row(p(w - 6.5, 6.5), p(w - 6.5, h - 6.5), p(-1.0, 0.0), 0.0),
    ];
    for f in &faces {
        f.pilasters(&mut img, &mut rng, (0.0, f.len()), &openings);
    }
    img
}

/// Two identical rooms side by side, a wrong loop closure waiting to happen: a 40 m × 24 m
/// building with a plain 2 m corridor ring (centre line 30 m × 14 m, 88 m around) around a
/// closed courtyard, and south of it two empty 6 m × 4 m rooms, each with one door in its
/// middle, 8 m apart, and the same box in the same corner of each. Scans from inside one
/// room match the other room's map almost perfectly 8 m away (`maps/twin_rooms`).
pub fn twin_rooms_world() -> OccupancyImage {
    let mut img = blank_world(40.0, 24.0, 1.0);
    // Corridor ring and rooms free, walls round them.
    fill_rect(&mut img, p(4.0, 4.0), p(36.0, 20.0), CellState::Free);
    fill_rect(&mut img, p(6.0, 6.0), p(34.0, 18.0), CellState::Unknown);
    draw_rect_walls(&mut img, p(4.0, 4.0), p(36.0, 20.0));
    draw_rect_walls(&mut img, p(6.0, 6.0), p(34.0, 18.0));
    for x0 in [8.0, 16.0] {
        fill_rect(&mut img, p(x0, 0.0), p(x0 + 6.0, 4.0), CellState::Free);
        draw_rect_walls(&mut img, p(x0, 0.0), p(x0 + 6.0, 4.0));
        fill_rect(
            &mut img,
            p(x0 + 2.5, 3.9),
            p(x0 + 3.5, 4.1),
            CellState::Free,
        );
        fill_rect(
            &mut img,
            p(x0 + 4.5, 0.3),
            p(x0 + 5.7, 1.1),
            CellState::Occupied,
        );
    }
    // A few features along the ring so the corridor itself can be matched.
    for (x, y) in [
        (4.2, 10.0),
        (4.2, 15.0),
        (25.0, 19.8),
        (35.8, 8.0),
        (30.0, 4.2),
    ] {
        fill_rect(
            &mut img,
            p(x - 0.2, y - 0.2),
            p(x + 0.2, y + 0.2),
            CellState::Occupied,
        );
    }
    img
}

/// The route of [`twin_rooms_world`]: into room A and out, once round the ring, into room B
/// and out, and on to room A's door (the true closure).
pub fn twin_rooms_route() -> Vec<Point2> {
    vec![
        p(5.0, 12.0),
        p(5.0, 5.0),
        p(11.0, 5.0),
        p(11.0, 2.0),
        p(11.0, 5.0),
        p(35.0, 5.0),
        p(35.0, 19.0),
        p(5.0, 19.0),
        p(5.0, 5.0),
        p(19.0, 5.0),
        p(19.0, 2.0),
        p(19.0, 5.0),
        p(35.0, 5.0),
        p(35.0, 19.0),
        p(5.0, 19.0),
        p(5.0, 5.0),
        p(11.0, 5.0),
        p(11.0, 2.0),
    ]
}

/// The default loop route (190 m): from the west corridor south and east along the south
/// corridor, once round the ring anticlockwise, and back down the west corridor past the
/// start to the south-west corner. The lap is closed where it began, in the west corridor,
/// heading the same way; by then the odometry (and a scan matcher that only looks at the
/// last metres) has drifted, and the map first seen there is what shows it.
pub fn loop_route() -> Vec<Point2> {
    vec![
        p(5.5, 16.0),
        p(5.5, 5.5),
        p(65.5, 5.5),
        p(65.5, 30.5),
        p(5.5, 30.5),
        p(5.5, 5.5),
        p(15.0, 5.5),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{follow_route, MotionConfig, Route};

    /// Extent `(min_x, min_y, max_x, max_y)` of the cells in state `s`, metres.
    fn extent(img: &OccupancyImage, s: CellState) -> (f64, f64, f64, f64) {
        let mut e = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for row in 0..img.height as i64 {
            for col in 0..img.width as i64 {
                if img.get(col, row) == Some(s) {
                    let (x, y) = img.cell_center(col, row);
                    e = (e.0.min(x), e.1.min(y), e.2.max(x), e.3.max(y));
                }
            }
        }
        e
    }

    /// Distance from `(x, y)` to the nearest occupied cell centre within `radius` (or
    /// `radius` if none).
    fn clearance(img: &OccupancyImage, x: f64, y: f64, radius: f64) -> f64 {
        let (c, r) = img.cell_of(x, y);
        let n = (radius / img.resolution_m).ceil() as i64 + 1;
        let mut best = radius;
        for row in r - n..=r + n {
            for col in c - n..=c + n {
                if img.get(col, row) == Some(CellState::Occupied) {
                    let (cx, cy) = img.cell_center(col, row);
                    // Distance to the cell's square, not its centre.
                    let dx = ((cx - x).abs() - 0.5 * img.resolution_m).max(0.0);
                    let dy = ((cy - y).abs() - 0.5 * img.resolution_m).max(0.0);
                    best = best.min(dx.hypot(dy));
                }
            }
        }
        best
    }

    fn check_route_clearance(img: &OccupancyImage, waypoints: Vec<Point2>) {
        let route = Route::new(waypoints).unwrap();
        let cfg = MotionConfig::default();
        let poses = follow_route(&route, &cfg);
        for (i, w) in route.waypoints.iter().enumerate() {
            let nearest = poses
                .iter()
                .map(|q| (q.x - w.x).hypot(q.y - w.y))
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest <= 0.5 * cfg.speed_mps / cfg.scan_rate_hz,
                "waypoint {i} missed"
            );
        }
        let mut worst = f64::INFINITY;
        for (k, pose) in poses.iter().enumerate() {
            assert_eq!(img.state_at(pose.x, pose.y), CellState::Free, "pose {k}");
            let c = clearance(img, pose.x, pose.y, 1.0);
            assert!(
                c >= 0.3,
                "pose {k} at ({:.2}, {:.2}): {c:.3} m from a wall",
                pose.x,
                pose.y
            );
            worst = worst.min(c);
        }
        assert!(
            worst < 1.0,
            "the test should see walls near the route ({worst})"
        );
    }

    #[test]
    fn office_is_a_30_m_square_building_with_unknown_outside() {
        let img = office_world();
        let (x0, y0, x1, y1) = extent(&img, CellState::Occupied);
        assert!(
            (x0 + 0.025).abs() < 1e-9 && (y0 + 0.025).abs() < 1e-9,
            "{x0} {y0}"
        );
        assert!(
            (x1 - 30.025).abs() < 1e-9 && (y1 - 30.025).abs() < 1e-9,
            "{x1} {y1}"
        );
        assert_eq!(img.state_at(-0.5, 15.0), CellState::Unknown);
        assert_eq!(img.state_at(6.5, 15.0), CellState::Free);
        let free_m2 = img.count(CellState::Free) as f64 * 0.05 * 0.05;
        assert!(free_m2 > 700.0 && free_m2 < 900.0, "{free_m2}");
    }

    #[test]
    fn walls_are_two_to_three_cells_thick() {
        let img = office_world();
        // Across the outer wall (x = 0), a partition between rooms (y = 13.5) and the wall
        // between the inner rooms (y = 15), away from furniture and pilasters.
        let probes = [
            (p(0.0, 15.25), true),
            (p(3.25, 13.5), false),
            (p(10.0, 15.0), false),
        ];
        for (at, vertical) in probes {
            let occupied = (-10..10)
                .filter(|&i| {
                    let o = i as f64 * 0.05 + 0.025;
                    let (x, y) = if vertical {
                        (at.x + o, at.y)
                    } else {
                        (at.x, at.y + o)
                    };
                    img.state_at(x, y) == CellState::Occupied
                })
                .count();
            assert!(
                (2..=3).contains(&occupied),
                "wall at {at:?}: {occupied} cells"
            );
        }
    }

    #[test]
    fn office_doors_are_one_metre_wide() {
        let img = office_world();
        // Door of the south room at x = 14.5 on the wall y = 5.5.
        let free: Vec<f64> = (0..60)
            .map(|i| 13.0 + i as f64 * 0.05 + 0.025)
            .filter(|&x| img.state_at(x, 5.5) == CellState::Free)
            .collect();
        let width = free.last().unwrap() - free[0] + 0.05;
        assert!((width - 1.0).abs() < 1e-9, "{width}");
    }

    #[test]
    fn loop_building_is_71_by_36_m_with_a_long_route() {
        let img = loop_world();
        let (x0, y0, x1, y1) = extent(&img, CellState::Occupied);
        assert!((x1 - x0 - 71.05).abs() < 1e-9 && (y1 - y0 - 36.05).abs() < 1e-9);
        let route = Route::new(loop_route()).unwrap();
        assert!(route.length_m() >= 150.0, "{}", route.length_m());
        // The lap closes: a later leg passes through the start again, in the start's
        // direction of travel.
        let w = loop_route();
        let (s0, s1) = (w[0], w[1]);
        let closes = w[2..].windows(2).any(|l| {
            let (a, b) = (l[0], l[1]);
            let on_leg = (a.x == s0.x && b.x == s0.x && a.y.max(b.y) > s0.y && a.y.min(b.y) < s0.y)
                || (a.y == s0.y && b.y == s0.y && a.x.max(b.x) > s0.x && a.x.min(b.x) < s0.x);
            let same_way = (b.x - a.x) * (s1.x - s0.x) + (b.y - a.y) * (s1.y - s0.y) > 0.0;
            on_leg && same_way
        });
        assert!(closes, "the route must pass its start again");
        assert_eq!(img.state_at(35.0, 18.0), CellState::Unknown, "courtyard");
    }

    #[test]
    fn office_route_is_a_closed_tour_of_about_100_m() {
        let route = Route::new(office_route()).unwrap();
        assert_eq!(office_route().first(), office_route().last());
        assert!(route.length_m() > 80.0 && route.length_m() < 120.0);
    }

    #[test]
    fn office_route_stays_30_cm_from_walls() {
        check_route_clearance(&office_world(), office_route());
    }

    #[test]
    fn loop_route_stays_30_cm_from_walls() {
        check_route_clearance(&loop_world(), loop_route());
    }

    /// Longest stretch (metres) of a straight corridor from `from` to `to` over which
    /// neither wall face (0.95 m to either side) nor the cells in front of it change state.
    fn longest_featureless_stretch(img: &OccupancyImage, from: Point2, to: Point2) -> f64 {
        let len = (to.x - from.x).hypot(to.y - from.y);
        let (ux, uy) = ((to.x - from.x) / len, (to.y - from.y) / len);
        let mut longest: f64 = 0.0;
        let mut last_change = 0.0;
        let probe = |s: f64, side: f64| {
            let (x, y) = (from.x + ux * s - uy * side, from.y + uy * s + ux * side);
            img.state_at(x, y)
        };
        // The wall's face cell (doors, niches) and the free cell in front of it (pilasters).
        let sides = [0.925, 0.975, -0.925, -0.975];
        let mut prev: Vec<CellState> = sides.iter().map(|&d| probe(0.0, d)).collect();
        let mut s = 0.0;
        while s < len {
            let now: Vec<CellState> = sides.iter().map(|&d| probe(s, d)).collect();
            if now != prev {
                longest = longest.max(s - last_change);
                last_change = s;
                prev = now;
            }
            s += 0.05;
        }
        longest.max(len - last_change)
    }

    #[test]
    fn corridors_have_structure_every_few_metres() {
        let office = office_world();
        let lp = loop_world();
        let corridors = [
            (&office, p(6.5, 6.5), p(23.5, 6.5)),
            (&office, p(23.5, 6.5), p(23.5, 23.5)),
            (&office, p(23.5, 23.5), p(6.5, 23.5)),
            (&office, p(6.5, 23.5), p(6.5, 6.5)),
            (&lp, p(5.5, 5.5), p(65.5, 5.5)),
            (&lp, p(65.5, 5.5), p(65.5, 30.5)),
            (&lp, p(65.5, 30.5), p(5.5, 30.5)),
            (&lp, p(5.5, 30.5), p(5.5, 5.5)),
        ];
        for (img, a, b) in corridors {
            let longest = longest_featureless_stretch(img, a, b);
            eprintln!("longest featureless {a:?} -> {b:?}: {longest:.2}");
            assert!(
                longest < 3.0,
                "corridor {a:?} -> {b:?}: {longest:.2} m without structure"
            );
        }
    }

    #[test]
    fn worlds_are_deterministic() {
        assert_eq!(loop_world(), loop_world());
        assert_eq!(office_world(), office_world());
    }
}
