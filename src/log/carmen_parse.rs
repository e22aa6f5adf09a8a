//! Parsing one CARMEN line into a message, and the laser settings `PARAM` lines change.
//! Shared by the reader and the writer so that the writer writes what the reader reads.

use super::error::LineProblem;
use super::record::{LaserGeometry, Param};
use crate::geometry::Pose2;
use std::f64::consts::PI;
use std::fmt;

/// Maximum range of old-format (`FLASER`/`RLASER`) scans when no `PARAM` gives one, metres:
/// the value the Intel log writes for "no return" (DESIGN.md).
pub const DEFAULT_OLD_FORMAT_MAX_RANGE_M: f64 = 81.83;

/// `PARAM` giving the front laser's offset on the robot: `x` (metres along the robot's x axis)
/// or `x y theta`.
pub(crate) const FRONT_OFFSET_PARAM: &str = "robot_frontlaser_offset";
/// `PARAM` giving the rear laser's offset: `x` (the laser then looks backwards, theta = pi) or
/// `x y theta`.
pub(crate) const REAR_OFFSET_PARAM: &str = "robot_rearlaser_offset";
/// `PARAM`s giving the front laser's maximum range, metres; the writer uses the first.
pub(crate) const FRONT_MAX_RANGE_PARAMS: [&str; 2] =
    ["robot_front_laser_max", "laser_front_laser_max_range"];
/// `PARAM`s giving the rear laser's maximum range, metres; the writer uses the first.
pub(crate) const REAR_MAX_RANGE_PARAMS: [&str; 2] =
    ["robot_rear_laser_max", "laser_rear_laser_max_range"];

/// The laser settings of old-format scans, as the `PARAM` lines read so far make them.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LaserParams {
    pub(crate) front_offset: Pose2,
    pub(crate) rear_offset: Pose2,
    pub(crate) front_max_range_m: f64,
    pub(crate) rear_max_range_m: f64,
}

impl LaserParams {
    pub(crate) fn new(default_max_range_m: f64) -> Self {
        LaserParams {
            front_offset: Pose2::IDENTITY,
            rear_offset: Pose2::new(0.0, 0.0, PI),
            front_max_range_m: default_max_range_m,
            rear_max_range_m: default_max_range_m,
        }
    }

    /// Applies a `PARAM` if it is one of the laser settings; other names are ignored.
    pub(crate) fn apply(&mut self, p: &Param) -> Result<(), LineProblem> {
        let name = p.name.as_str();
        if name == FRONT_OFFSET_PARAM {
            self.front_offset = parse_offset(p, 0.0)?;
        } else if name == REAR_OFFSET_PARAM {
            self.rear_offset = parse_offset(p, PI)?;
        } else if FRONT_MAX_RANGE_PARAMS.contains(&name) {
            self.front_max_range_m = parse_max_range(p)?;
        } else if REAR_MAX_RANGE_PARAMS.contains(&name) {
            self.rear_max_range_m = parse_max_range(p)?;
        }
        Ok(())
    }
}

/// The value of an offset `PARAM` for `offset`, as [`LaserParams::apply`] reads it back.
pub(crate) fn offset_param_value(offset: Pose2, implied_theta: f64) -> String {
    if offset.y == 0.0 && offset.theta == implied_theta {
        format!("{}", offset.x)
    } else {
        format!("{} {} {}", offset.x, offset.y, offset.theta)
    }
}

fn parse_offset(p: &Param, implied_theta: f64) -> Result<Pose2, LineProblem> {
    let bad = || LineProblem::BadParam {
        name: p.name.clone(),
        value: p.value.clone(),
        expected: "x in metres, or 'x y theta' (metres, radians), all finite",
    };
    let nums: Vec<f64> = p
        .value
        .split_ascii_whitespace()
        .map(|t| t.parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(bad)?;
    match nums.as_slice() {
        [x] => Ok(Pose2::new(*x, 0.0, implied_theta)),
        [x, y, theta] => Ok(Pose2::new(*x, *y, *theta)),
        _ => Err(bad()),
    }
}

fn parse_max_range(p: &Param) -> Result<f64, LineProblem> {
    match p.value.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(LineProblem::BadParam {
            name: p.name.clone(),
            value: p.value.clone(),
            expected: "a positive range in metres",
        }),
    }
}

/// The three fields every message ends with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Stamp<'a> {
    pub(crate) ipc_s: f64,
    pub(crate) host: &'a str,
    pub(crate) logger_s: f64,
}

/// One parsed line.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Message<'a> {
    /// `FLASER` (rear = false) or `RLASER` (rear = true); the laser pose on the line is checked
    /// but not used: the offset comes from `PARAM`s.
    OldLaser {
        rear: bool,
        ranges: Vec<f64>,
        odometry: Pose2,
        stamp: Stamp<'a>,
    },
    /// `ROBOTLASER1`.
    RobotLaser {
        ranges: Vec<f64>,
        geometry: LaserGeometry,
        laser: Pose2,
        robot: Pose2,
        stamp: Stamp<'a>,
    },
    /// `RAWLASERn`, n in 1..=4.
    RawLaser {
        number: u8,
        ranges: Vec<f64>,
        geometry: LaserGeometry,
        stamp: Stamp<'a>,
    },
    /// `ODOM`.
    Odom { pose: Pose2, stamp: Stamp<'a> },
    /// `PARAM`.
    Param(Param),
    /// Any other message type, by name.
    Other(&'a str),
}

/// What a field means, for error messages (formatted only when there is an error).
#[derive(Clone, Copy)]
enum Field {
    Range(usize),
    Remission(usize),
    Named(&'static str),
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Field::Range(i) => write!(f, "range {i}"),
            Field::Remission(i) => write!(f, "remission {i}"),
            Field::Named(s) => f.write_str(s),
        }
    }
}

const OLD_FORMAT: &str =
    "name n ranges... x y theta odom_x odom_y odom_theta ipc_timestamp host logger_timestamp";
const ODOM_FORMAT: &str = "ODOM x y theta tv rv accel ipc_timestamp host logger_timestamp";
const PARAM_FORMAT: &str = "PARAM name value ipc_timestamp host logger_timestamp";
const BEAM_FORMAT: &str = "name type start_angle fov resolution max_range accuracy \
                           remission_mode n ranges... m remissions... ...";

/// The whitespace-separated fields of one line; field 1 is the message name.
struct Fields<'a> {
    toks: Vec<&'a str>,
}

impl<'a> Fields<'a> {
    fn message(&self) -> &'a str {
        self.toks.first().copied().unwrap_or("")
    }

    fn text(&self, idx: usize) -> &'a str {
        self.toks.get(idx).copied().unwrap_or("")
    }

    fn num(&self, idx: usize, what: Field) -> Result<f64, LineProblem> {
        let text = self.text(idx);
        text.parse::<f64>().map_err(|_| LineProblem::NotANumber {
            message: self.message().to_string(),
            field: idx + 1,
            what: what.to_string(),
            text: text.to_string(),
        })
    }

    fn finite(&self, idx: usize, what: Field) -> Result<f64, LineProblem> {
        let v = self.num(idx, what)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(LineProblem::NotFinite {
                message: self.message().to_string(),
                field: idx + 1,
                what: what.to_string(),
                text: self.text(idx).to_string(),
            })
        }
    }

    /// A count, checked against `limit` before anyone allocates for it.
    fn count(&self, idx: usize, what: &'static str, limit: usize) -> Result<usize, LineProblem> {
        let text = self.text(idx);
        let n = text.parse::<usize>().ok().or_else(|| {
            // Tolerate counts written as floats ("180.0"), nothing fractional or negative.
            let v = text.parse::<f64>().ok()?;
            (v >= 0.0 && v.fract() == 0.0 && v <= usize::MAX as f64).then_some(v as usize)
        });
        let n = n.ok_or_else(|| LineProblem::BadCount {
            message: self.message().to_string(),
            field: idx + 1,
            what: format!("{what} count"),
            text: text.to_string(),
        })?;
        if n > limit {
            return Err(LineProblem::TooManyBeams {
                message: self.message().to_string(),
                what: what.to_string(),
                announced: n,
                limit,
            });
        }
        Ok(n)
    }

    fn pose(&self, idx: usize, names: [&'static str; 3]) -> Result<Pose2, LineProblem> {
        Ok(Pose2::new(
            self.finite(idx, Field::Named(names[0]))?,
            self.finite(idx + 1, Field::Named(names[1]))?,
            self.finite(idx + 2, Field::Named(names[2]))?,
        ))
    }

    fn values(
        &self,
        start: usize,
        n: usize,
        what: fn(usize) -> Field,
    ) -> Result<Vec<f64>, LineProblem> {
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            out.push(self.num(start + i, what(i + 1))?);
        }
        Ok(out)
    }

    /// The last three fields: ipc timestamp, host, logger timestamp.
    fn stamp(&self) -> Result<Stamp<'a>, LineProblem> {
        let n = self.toks.len();
        Ok(Stamp {
            ipc_s: self.finite(n - 3, Field::Named("ipc timestamp"))?,
            host: self.text(n - 2),
            logger_s: self.finite(n - 1, Field::Named("logger timestamp"))?,
        })
    }

    fn field_count(&self, expected: usize, format: &'static str) -> LineProblem {
        LineProblem::FieldCount {
            message: self.message().to_string(),
            found: self.toks.len(),
            expected,
            format,
        }
    }

    fn mismatch(&self, what: &str, announced: usize, found: usize) -> LineProblem {
        LineProblem::CountMismatch {
            message: self.message().to_string(),
            what: what.to_string(),
            announced,
            found,
        }
    }
}

/// Parses one non-empty, non-comment line. `max_beams` bounds every announced count.
pub(crate) fn parse_line(line: &str, max_beams: usize) -> Result<Message<'_>, LineProblem> {
    let f = Fields {
        toks: line.split_ascii_whitespace().collect(),
    };
    match f.message() {
        "FLASER" => parse_old_laser(&f, false, max_beams),
        "RLASER" => parse_old_laser(&f, true, max_beams),
        "ROBOTLASER1" => parse_robot_laser(&f, max_beams),
        name @ ("RAWLASER1" | "RAWLASER2" | "RAWLASER3" | "RAWLASER4") => {
            let number = name.as_bytes().last().map_or(1, |b| b - b'0');
            let (geometry, ranges, _) = parse_beams(&f, 3, max_beams)?;
            Ok(Message::RawLaser {
                number,
                ranges,
                geometry,
                stamp: f.stamp()?,
            })
        }
        "ODOM" => {
            if f.toks.len() != 10 {
                return Err(f.field_count(10, ODOM_FORMAT));
            }
            let pose = f.pose(1, ["x", "y", "theta"])?;
            for (k, name) in ["tv", "rv", "accel"].into_iter().enumerate() {
                f.num(4 + k, Field::Named(name))?;
            }
            Ok(Message::Odom {
                pose,
                stamp: f.stamp()?,
            })
        }
        "PARAM" => parse_param(&f),
        other => Ok(Message::Other(other)),
    }
}

fn parse_old_laser<'a>(
    f: &Fields<'a>,
    rear: bool,
    max_beams: usize,
) -> Result<Message<'a>, LineProblem> {
    const FIXED: usize = 11; // name, n, laser pose 3, odom pose 3, stamp 3
    if f.toks.len() < 2 {
        return Err(f.field_count(FIXED, OLD_FORMAT));
    }
    let n = f.count(1, "ranges", max_beams)?;
    if f.toks.len() != n + FIXED {
        return Err(f.mismatch("ranges", n, f.toks.len().saturating_sub(FIXED)));
    }
    let ranges = f.values(2, n, Field::Range)?;
    f.pose(2 + n, ["laser x", "laser y", "laser theta"])?;
    let odometry = f.pose(5 + n, ["odom x", "odom y", "odom theta"])?;
    Ok(Message::OldLaser {
        rear,
        ranges,
        odometry,
        stamp: f.stamp()?,
    })
}

fn parse_robot_laser<'a>(f: &Fields<'a>, max_beams: usize) -> Result<Message<'a>, LineProblem> {
    let (geometry, ranges, next) = parse_beams(f, 14, max_beams)?;
    let laser = f.pose(next, ["laser x", "laser y", "laser theta"])?;
    let robot = f.pose(next + 3, ["robot x", "robot y", "robot theta"])?;
    let names = ["tv", "rv", "forward safety", "side safety", "turn axis"];
    for (k, name) in names.into_iter().enumerate() {
        f.num(next + 6 + k, Field::Named(name))?;
    }
    Ok(Message::RobotLaser {
        ranges,
        geometry,
        laser,
        robot,
        stamp: f.stamp()?,
    })
}

/// The beam block shared by `ROBOTLASER1` and `RAWLASERn`, followed by `tail` more fields.
/// Returns the geometry, the ranges and the index of the first field after the remissions.
fn parse_beams(
    f: &Fields<'_>,
    tail: usize,
    max_beams: usize,
) -> Result<(LaserGeometry, Vec<f64>, usize), LineProblem> {
    let fixed = 10 + tail; // name, 7 header fields, n, m, tail
    let len = f.toks.len();
    if len < 9 {
        return Err(f.field_count(fixed, BEAM_FORMAT));
    }
    let n = f.count(8, "ranges", max_beams)?;
    let found = len.saturating_sub(fixed);
    if len < n + fixed {
        return Err(f.mismatch("ranges", n, found));
    }
    let m = match f.count(9 + n, "remissions", max_beams) {
        Ok(m) => m,
        Err(LineProblem::BadCount { .. }) if len != n + fixed => {
            return Err(f.mismatch("ranges", n, found))
        }
        Err(e) => return Err(e),
    };
    if len != n + m + fixed {
        let what = if m == 0 {
            "ranges"
        } else {
            "ranges and remissions"
        };
        return Err(f.mismatch(what, n + m, found));
    }
    f.num(1, Field::Named("laser type"))?;
    let start_angle_rad = f.finite(2, Field::Named("start angle"))?;
    let fov_rad = f.finite(3, Field::Named("field of view"))?;
    let resolution_rad = f.finite(4, Field::Named("angular resolution"))?;
    let max_range_m = f.finite(5, Field::Named("maximum range"))?;
    f.num(6, Field::Named("accuracy"))?;
    f.num(7, Field::Named("remission mode"))?;
    let ranges = f.values(9, n, Field::Range)?;
    for i in 0..m {
        f.num(10 + n + i, Field::Remission(i + 1))?;
    }
    let angle_increment_rad = if resolution_rad != 0.0 || n < 2 {
        resolution_rad
    } else {
        fov_rad / (n as f64 - 1.0)
    };
    let geometry = LaserGeometry {
        start_angle_rad,
        angle_increment_rad,
        max_range_m,
    };
    Ok((geometry, ranges, 10 + n + m))
}

/// `PARAM name value [ipc_ts] host logger_ts`. The Intel and ACES logs write
/// `PARAM name value host logger_ts`; newer CARMEN writes the ipc timestamp too. The value is
/// what remains between the name and the trailing fields, its words joined by one space.
fn parse_param<'a>(f: &Fields<'a>) -> Result<Message<'a>, LineProblem> {
    if f.toks.len() < 3 {
        return Err(f.field_count(6, PARAM_FORMAT));
    }
    let is_num = |t: &str| t.parse::<f64>().is_ok();
    let mut rest = f.toks.get(2..).unwrap_or(&[]);
    if rest.len() >= 3 && rest.last().is_some_and(|t| is_num(t)) {
        rest = rest.get(..rest.len() - 2).unwrap_or(&[]); // host, logger timestamp
        if rest.len() >= 2 && rest.last().is_some_and(|t| is_num(t)) {
            rest = rest.get(..rest.len() - 1).unwrap_or(&[]); // ipc timestamp
        }
    }
    Ok(Message::Param(Param {
        name: f.text(1).to_string(),
        value: rest.join(" "),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn param(line: &str) -> Param {
        match parse_line(line, 10) {
            Ok(Message::Param(p)) => p,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn param_value_is_found_with_two_or_three_trailing_fields() {
        assert_eq!(param("PARAM a 0.0 nohost 0").value, "0.0");
        assert_eq!(param("PARAM a 0.0 12.5 nohost 0").value, "0.0");
        assert_eq!(param("PARAM a on nohost 0").value, "on");
        assert_eq!(param("PARAM a 1 2 3 0 nohost 0").value, "1 2 3");
        assert_eq!(param("PARAM a some words").value, "some words");
        assert_eq!(param("PARAM a 7").value, "7");
    }

    #[test]
    fn offset_params_read_one_or_three_numbers() {
        let mut lp = LaserParams::new(80.0);
        let p = |n: &str, v: &str| Param {
            name: n.into(),
            value: v.into(),
        };
        lp.apply(&p(FRONT_OFFSET_PARAM, "0.04")).unwrap();
        assert_eq!(lp.front_offset, Pose2::new(0.04, 0.0, 0.0));
        lp.apply(&p(REAR_OFFSET_PARAM, "-0.1")).unwrap();
        assert_eq!(lp.rear_offset, Pose2::new(-0.1, 0.0, PI));
        lp.apply(&p(FRONT_OFFSET_PARAM, "1 2 0.5")).unwrap();
        assert_eq!(lp.front_offset, Pose2::new(1.0, 2.0, 0.5));
        lp.apply(&p("laser_front_laser_max_range", "30")).unwrap();
        assert_eq!(lp.front_max_range_m, 30.0);
        assert!(lp.apply(&p(FRONT_OFFSET_PARAM, "1 2")).is_err());
        assert!(lp.apply(&p(FRONT_OFFSET_PARAM, "nan")).is_err());
        assert!(lp.apply(&p("robot_front_laser_max", "-3")).is_err());
        assert!(lp.apply(&p("robot_use_laser", "on")).is_ok());
    }

    #[test]
    fn offset_param_value_reads_back_to_the_same_offset() {
        for (offset, implied, param) in [
            (Pose2::new(0.25, 0.0, 0.0), 0.0, FRONT_OFFSET_PARAM),
            (Pose2::new(0.25, 0.1, 0.3), 0.0, FRONT_OFFSET_PARAM),
            (Pose2::new(-0.2, 0.0, PI), PI, REAR_OFFSET_PARAM),
            (Pose2::new(-0.2, 0.0, 0.0), PI, REAR_OFFSET_PARAM),
        ] {
            let mut lp = LaserParams::new(80.0);
            let value = offset_param_value(offset, implied);
            lp.apply(&Param {
                name: param.into(),
                value,
            })
            .unwrap();
            let got = if param == FRONT_OFFSET_PARAM {
                lp.front_offset
            } else {
                lp.rear_offset
            };
            assert_eq!(got, offset);
        }
    }

    #[test]
    fn robotlaser_resolution_zero_falls_back_to_fov() {
        let line = "ROBOTLASER1 0 -1.5 3 0 50 0 0 4 1 2 3 4 0 0 0 0 0 0 0 0 0 0 0 0 1 h 2";
        match parse_line(line, 10).unwrap() {
            Message::RobotLaser { geometry, .. } => {
                assert_eq!(geometry.angle_increment_rad, 1.0)
            }
            other => panic!("{other:?}"),
        }
    }
}
