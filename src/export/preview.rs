//! A PNG preview of a map with the robot's trajectory drawn on it.
//!
//! Same orientation as the PGM (top row = largest y). Free cells are near-white, occupied
//! black, unknown grey (the PGM's grey levels); the trajectory is a blue polyline with a green
//! square at the start and a red one at the end. Stretches of the trajectory the map check
//! found disagreeing with the map are drawn in magenta, three pixels wide. The map's yaw is
//! ignored (gridslam writes 0).

use super::atomic::write_bytes_atomically;
use super::error::ExportError;
use super::{CellState, OccupancyImage};
use crate::geometry::Pose2;
use image::ImageEncoder;
use std::path::Path;

/// Colour of a free cell.
pub const FREE_RGB: [u8; 3] = [254, 254, 254];
/// Colour of an occupied cell.
pub const OCCUPIED_RGB: [u8; 3] = [0, 0, 0];
/// Colour of an unknown cell.
pub const UNKNOWN_RGB: [u8; 3] = [205, 205, 205];
/// Colour of the trajectory line.
pub const TRAJECTORY_RGB: [u8; 3] = [20, 90, 255];
/// Colour of the trajectory where the map check found it disagreeing with the map.
pub const DISAGREE_RGB: [u8; 3] = [230, 0, 200];
/// Colour of the start marker.
pub const START_RGB: [u8; 3] = [0, 190, 0];
/// Colour of the end marker.
pub const END_RGB: [u8; 3] = [230, 0, 0];
/// The largest preview written, in pixels (3 bytes each in memory).
pub const MAX_PREVIEW_PIXELS: usize = 200_000_000;

/// Writes a PNG (RGB, 8-bit) of `image` with `trajectory` drawn on it, `scale` pixels per
/// cell in each direction (1 for most maps, 2 or more for small ones), atomically.
///
/// The trajectory is a polyline through the poses' positions (Bresenham lines between
/// consecutive poses, clipped to the image; non-finite poses break the line), with
/// square markers at the first (green) and last (red) pose.
pub fn save_preview(
    image: &OccupancyImage,
    trajectory: &[Pose2],
    path: &Path,
    scale: u32,
) -> Result<(), ExportError> {
    save_preview_marked(image, trajectory, &[], path, scale)
}

/// [`save_preview`] with the trajectory's poses in `marked` (ranges of pose indices, e.g.
/// the stretches the map check found disagreeing) drawn in [`DISAGREE_RGB`], three pixels
/// wide.
pub fn save_preview_marked(
    image: &OccupancyImage,
    trajectory: &[Pose2],
    marked: &[std::ops::Range<usize>],
    path: &Path,
    scale: u32,
) -> Result<(), ExportError> {
    let canvas = render(image, trajectory, marked, scale, path)?;
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(
            &canvas.rgb,
            canvas.width as u32,
            canvas.height as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| ExportError::invalid(path, "preview", format!("PNG encoding failed: {e}")))?;
    write_bytes_atomically(path, &png)
}

/// An RGB raster, rows top first.
struct Canvas {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return;
        }
        let i = (y as usize * self.width + x as usize) * 3;
        if let Some(px) = self.rgb.get_mut(i..i + 3) {
            px.copy_from_slice(&colour);
        }
    }

    /// Bresenham's line from `a` to `b` (both ends included).
    fn line(&mut self, (mut x0, mut y0): (i64, i64), (x1, y1): (i64, i64), colour: [u8; 3]) {
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = ((x1 - x0).signum(), (y1 - y0).signum());
        let mut err = dx + dy;
        loop {
            self.put(x0, y0, colour);
            if x0 == x1 && y0 == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x0 += sx;
            }
            if e2 <= dx {
                err += dx;
                y0 += sy;
            }
        }
    }

    fn square(&mut self, (x, y): (i64, i64), half: i64, colour: [u8; 3]) {
        for yy in y - half..=y + half {
            for xx in x - half..=x + half {
                self.put(xx, yy, colour);
            }
        }
    }
}

fn render(
    image: &OccupancyImage,
    trajectory: &[Pose2],
    marked: &[std::ops::Range<usize>],
    scale: u32,
    path: &Path,
) -> Result<Canvas, ExportError> {
    if scale == 0 {
        return Err(ExportError::invalid(
            path,
            "scale",
            "must be at least 1 pixel per cell",
        ));
    }
    super::map_server::check_cell_count(image, path)?;
    if image.cells.is_empty() {
        return Err(ExportError::invalid(
            path,
            "map",
            "has no cells".to_string(),
        ));
    }
    if !(image.resolution_m.is_finite() && image.resolution_m > 0.0) {
        return Err(ExportError::invalid(
            path,
            "map resolution",
            "must be positive",
        ));
    }
    let s = scale as usize;
    let size = image
        .width
        .checked_mul(s)
        .zip(image.height.checked_mul(s))
        .filter(|&(w, h)| {
            w <= u32::MAX as usize
                && h <= u32::MAX as usize
                && w.checked_mul(h).is_some_and(|n| n <= MAX_PREVIEW_PIXELS)
        });
    let Some((width, height)) = size else {
        return Err(ExportError::invalid(
            path,
            "scale",
            format!(
                "{}×{} cells at {scale} pixels per cell exceed {MAX_PREVIEW_PIXELS} pixels; \
                 use a smaller scale",
                image.width, image.height
            ),
        ));
    };
    let mut canvas = Canvas {
        width,
        height,
        rgb: vec![0; width * height * 3],
    };
    // Cells: OccupancyImage rows are bottom first, the canvas's top first.
    for (map_row, cells) in image.cells.chunks_exact(image.width).enumerate() {
        let top = (image.height - 1 - map_row) * s;
        for (col, cell) in cells.iter().enumerate() {
            let colour = match cell {
                CellState::Free => FREE_RGB,
                CellState::Occupied => OCCUPIED_RGB,
                CellState::Unknown => UNKNOWN_RGB,
            };
            for y in top..top + s {
                let start = (y * width + col * s) * 3;
                if let Some(px) = canvas.rgb.get_mut(start..start + 3 * s) {
                    for p in px.chunks_exact_mut(3) {
                        p.copy_from_slice(&colour);
                    }
                }
            }
        }
    }

    // Continuous canvas coordinates of a pose: pixel (i, j) covers [i, i+1) × [j, j+1).
    let to_canvas = |p: &Pose2| -> Option<(f64, f64)> {
        let u = (p.x - image.origin_x_m) / image.resolution_m * scale as f64;
        let v = height as f64 - (p.y - image.origin_y_m) / image.resolution_m * scale as f64;
        (u.is_finite() && v.is_finite()).then_some((u, v))
    };
    let (w_f, h_f) = (width as f64, height as f64);
    let pixel = |(u, v): (f64, f64)| -> (i64, i64) {
        // Callers pass points clipped to the canvas, so the casts are in range.
        (
            (u.floor() as i64).clamp(0, width as i64 - 1),
            (v.floor() as i64).clamp(0, height as i64 - 1),
        )
    };
    for pair in trajectory.windows(2) {
        let (Some(a), Some(b)) = (to_canvas(&pair[0]), to_canvas(&pair[1])) else {
            continue;
        };
        if let Some((a, b)) = clip(a, b, w_f, h_f) {
            canvas.line(pixel(a), pixel(b), TRAJECTORY_RGB);
        }
    }
    for range in marked {
        let Some(poses) = trajectory.get(range.start..range.end.min(trajectory.len())) else {
            continue;
        };
        for pair in poses.windows(2) {
            let (Some(a), Some(b)) = (to_canvas(&pair[0]), to_canvas(&pair[1])) else {
                continue;
            };
            if let Some((a, b)) = clip(a, b, w_f, h_f) {
                let ((ax, ay), (bx, by)) = (pixel(a), pixel(b));
                for (dx, dy) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)] {
                    canvas.line((ax + dx, ay + dy), (bx + dx, by + dy), DISAGREE_RGB);
                }
            }
        }
    }
    let half = i64::from(scale.max(2));
    let inside = |(u, v): (f64, f64)| (0.0..w_f).contains(&u) && (0.0..h_f).contains(&v);
    let first = trajectory.iter().find_map(to_canvas);
    let last = trajectory.iter().rev().find_map(to_canvas);
    if let Some(p) = first.filter(|&p| inside(p)) {
        canvas.square(pixel(p), half, START_RGB);
    }
    if let Some(p) = last.filter(|&p| inside(p)) {
        canvas.square(pixel(p), half, END_RGB);
    }
    Ok(canvas)
}

/// Liang–Barsky clipping of segment `a`–`b` to `[0, w] × [0, h]`.
fn clip(a: (f64, f64), b: (f64, f64), w: f64, h: f64) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0), (dx, w - a.0), (-dy, a.1), (dy, h - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None; // parallel to this edge and outside it
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    (t0 <= t1).then_some({
        (
            (a.0 + t0 * dx, a.1 + t0 * dy),
            (a.0 + t1 * dx, a.1 + t1 * dy),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> OccupancyImage {
        // 10 × 6 cells of 0.5 m from (-1, -2); one occupied cell at (7, 4).
        let mut m = OccupancyImage::new(10, 6, 0.5, -1.0, -2.0, CellState::Free);
        m.set(7, 4, CellState::Occupied);
        m.set(0, 0, CellState::Unknown);
        m
    }

    fn load(path: &Path) -> image::RgbImage {
        image::open(path).unwrap().into_rgb8()
    }

    /// Canvas pixel under world point (x, y) at `scale`.
    fn px(m: &OccupancyImage, x: f64, y: f64, scale: u32) -> (u32, u32) {
        let s = f64::from(scale);
        let u = ((x - m.origin_x_m) / m.resolution_m * s).floor() as u32;
        let v = (m.height as f64 * s - (y - m.origin_y_m) / m.resolution_m * s).floor() as u32;
        (u, v)
    }

    #[test]
    fn preview_has_scaled_size_and_cell_colours_top_row_first() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.png");
        let m = map();
        save_preview(&m, &[], &path, 2).unwrap();
        let img = load(&path);
        assert_eq!(img.dimensions(), (20, 12));
        // Occupied cell (7, 4): canvas rows (6-1-4)*2 .. +2, columns 14..16.
        for (x, y) in [(14, 2), (15, 3)] {
            assert_eq!(img.get_pixel(x, y).0, OCCUPIED_RGB);
        }
        assert_eq!(img.get_pixel(0, 11).0, UNKNOWN_RGB); // cell (0, 0) is bottom-left
        assert_eq!(img.get_pixel(0, 0).0, FREE_RGB);
    }

    /// A four-pose trajectory across [`map`].
    fn four_poses() -> [Pose2; 4] {
        [
            Pose2::new(-0.5, -1.5, 0.0),
            Pose2::new(1.6, -1.2, 0.3),
            Pose2::new(1.7, 0.9, 1.0),
            Pose2::new(3.2, 0.7, 2.0),
        ]
    }

    #[test]
    fn marked_stretches_are_drawn_in_the_disagreement_colour() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.png");
        let m = map();
        let traj = four_poses();
        save_preview_marked(&m, &traj, &[1..3, 7..9], &path, 4).unwrap();
        let img = load(&path);
        // Segment 1-2 is marked, segment 0-1 is not; a range past the end is ignored.
        let (x, y) = px(&m, 1.65, -0.15, 4);
        assert_eq!(img.get_pixel(x, y).0, DISAGREE_RGB);
        let (x, y) = px(&m, 0.55, -1.35, 4);
        assert_eq!(img.get_pixel(x, y).0, TRAJECTORY_RGB);
    }

    #[test]
    fn trajectory_is_drawn_with_markers_at_its_ends() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.png");
        let m = map();
        let traj = four_poses();
        save_preview(&m, &traj, &path, 1).unwrap();
        let img = load(&path);
        for p in &traj[1..3] {
            let (x, y) = px(&m, p.x, p.y, 1);
            assert_eq!(img.get_pixel(x, y).0, TRAJECTORY_RGB, "{p:?}");
        }
        // Midway along the vertical-ish segment the line is drawn too.
        let (x, y) = px(&m, 1.65, -0.15, 1);
        assert_eq!(img.get_pixel(x, y).0, TRAJECTORY_RGB);
        let (x, y) = px(&m, traj[0].x, traj[0].y, 1);
        assert_eq!(img.get_pixel(x, y).0, START_RGB);
        let (x, y) = px(&m, traj[3].x, traj[3].y, 1);
        assert_eq!(img.get_pixel(x, y).0, END_RGB);
        // A free cell far from the path stays free.
        assert_eq!(img.get_pixel(9, 5).0, FREE_RGB);
    }

    #[test]
    fn trajectory_leaving_the_map_and_non_finite_poses_are_clipped_not_fatal() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.png");
        let m = map();
        let traj = [
            Pose2::new(0.1, 0.1, 0.0),
            Pose2::new(1e12, 0.1, 0.0),
            Pose2::new(f64::NAN, 0.0, 0.0),
            Pose2::new(0.1, -1e12, 0.0),
        ];
        save_preview(&m, &traj, &path, 1).unwrap();
        let img = load(&path);
        // The horizontal line reaches the right edge at y = 0.1.
        let (_, y) = px(&m, 0.0, 0.1, 1);
        assert_eq!(img.get_pixel(9, y).0, TRAJECTORY_RGB);
    }

    #[test]
    fn zero_scale_and_oversized_previews_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.png");
        let err = save_preview(&map(), &[], &path, 0).unwrap_err();
        assert!(err.to_string().contains("scale"), "{err}");
        let err = save_preview(&map(), &[], &path, 100_000).unwrap_err();
        assert!(err.to_string().contains("smaller scale"), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn clip_keeps_inside_part_of_a_crossing_segment() {
        let ((ax, ay), (bx, by)) = clip((-5.0, 5.0), (15.0, 5.0), 10.0, 10.0).unwrap();
        assert_eq!((ax, ay, bx, by), (0.0, 5.0, 10.0, 5.0));
        assert!(clip((-5.0, -5.0), (-1.0, 20.0), 10.0, 10.0).is_none());
    }
}
