//! Command-line tests: every subcommand on the bundled data, determinism across thread
//! counts, and the errors a user sees.

use assert_cmd::Command;
use predicates::prelude::*;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

fn maps(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("maps")
        .join(name)
}

fn gridslam() -> Command {
    Command::cargo_bin("gridslam").unwrap()
}

/// The first `lines` lines of the bundled office log, as a plain file.
fn short_office_log(dir: &Path, lines: usize) -> PathBuf {
    let f = std::fs::File::open(maps("office").join("log.clf.gz")).unwrap();
    let r = std::io::BufReader::new(flate2::read::GzDecoder::new(f));
    let path = dir.join("short.clf");
    let mut out = std::fs::File::create(&path).unwrap();
    for line in r.lines().take(lines) {
        writeln!(out, "{}", line.unwrap()).unwrap();
    }
    path
}

/// A copy of `log` in which the laser returns nothing at the FLASER lines `from..to`
/// (every range set to the old format's 81.83 m, "no return").
fn with_dropout(log: &Path, dir: &Path, from: usize, to: usize) -> PathBuf {
    let path = dir.join("dropout.clf");
    let mut out = std::fs::File::create(&path).unwrap();
    let mut k = 0;
    for line in std::fs::read_to_string(log).unwrap().lines() {
        let mut fields: Vec<String> = line.split_whitespace().map(str::to_string).collect();
        if fields.first().is_some_and(|f| f == "FLASER") {
            if (from..to).contains(&k) {
                let n: usize = fields[1].parse().unwrap();
                fields[2..2 + n]
                    .iter_mut()
                    .for_each(|r| *r = "81.83".into());
            }
            k += 1;
        }
        writeln!(out, "{}", fields.join(" ")).unwrap();
    }
    path
}

/// Runs `gridslam map LOG -o OUT ARGS...` (ARGS before the log) and expects success.
fn map_into(out: &Path, args: &[&str], log: &Path) {
    gridslam()
        .args(["map", "-o"])
        .arg(out)
        .args(args)
        .arg(log)
        .assert()
        .success();
}

/// Asserts that the files `names` are byte-identical in the directories `a` and `b`.
fn assert_same_files(a: &Path, b: &Path, names: &[&str], what: &str) {
    for f in names {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{what}: {f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn map_writes_every_output_and_they_read_back() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let log = short_office_log(tmp.path(), 1200);
    gridslam()
        .args(["map", "-q", "--particles", "8", "-o"])
        .arg(&out)
        .arg(&log)
        .assert()
        .success();
    for f in [
        "map.pgm",
        "map.yaml",
        "map.png",
        "trajectory.tum",
        "stats.json",
        "config.toml",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let map = gridslam::export::load_map(&out.join("map.yaml")).unwrap();
    assert!(map.count(gridslam::export::CellState::Occupied) > 100);
    let traj = gridslam::export::read_tum(&out.join("trajectory.tum")).unwrap();
    let (scans, _, _) = gridslam::log::read_all(&log, &Default::default()).unwrap();
    assert_eq!(traj.len(), scans.len(), "a pose for every scan");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    assert_eq!(stats["scans"], scans.len());
    assert_eq!(stats["particles"], 8);
    assert!(!stats["steps"].as_array().unwrap().is_empty());
    let cfg: gridslam::filter::MapperConfig =
        toml::from_str(&std::fs::read_to_string(out.join("config.toml")).unwrap()).unwrap();
    assert_eq!(cfg.particles, 8);
    // The written config reproduces the run.
    let again = tmp.path().join("again");
    gridslam()
        .args(["map", "-q", "--config"])
        .arg(out.join("config.toml"))
        .arg("-o")
        .arg(&again)
        .arg(&log)
        .assert()
        .success();
    assert_eq!(
        std::fs::read(out.join("trajectory.tum")).unwrap(),
        std::fs::read(again.join("trajectory.tum")).unwrap()
    );
}

#[test]
fn same_seed_gives_byte_identical_outputs_with_one_and_two_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let log = short_office_log(tmp.path(), 1600);
    // The defaults, and the paper's proposal (its default sampling, on the principal axes)
    // with the wide search at every processed scan and the climb's coarse steps on a subset
    // of the beams, and on the 3 x 3 x 3 grid; and with blind particles dead-reckoning.
    for (name, extra) in [
        ("default", &[][..]),
        (
            "gaussian-wide",
            &[
                "--proposal",
                "gaussian",
                "--wide-search",
                "always",
                "--coarse-beam-stride",
                "3",
            ][..],
        ),
        (
            "gaussian-grid",
            &["--proposal", "gaussian", "--gaussian-sampling", "grid"][..],
        ),
        // The laser out for 40 s (16 m) after 56 m: blind particles dead-reckon with the
        // learnt drift and draw the learnt scatter's noise.
        ("dropout", &[][..]),
    ] {
        let log = if name == "dropout" {
            with_dropout(&log, tmp.path(), 700, 900)
        } else {
            log.clone()
        };
        let run = |threads: &str| {
            let out = tmp.path().join(format!("{name}-t{threads}"));
            let args = [
                &[
                    "-q",
                    "--seed",
                    "11",
                    "--particles",
                    "12",
                    "--threads",
                    threads,
                ][..],
                extra,
            ]
            .concat();
            map_into(&out, &args, &log);
            out
        };
        let (a, b) = (run("1"), run("2"));
        let files = [
            "map.pgm",
            "map.yaml",
            "map.png",
            "trajectory.tum",
            "config.toml",
        ];
        assert_same_files(&a, &b, &files, &format!("{name}, 1 and 2 threads"));
    }
}

#[test]
fn a_log_read_again_from_the_file_maps_as_the_one_held_in_memory() {
    // Two particles close the loop log's lap in the back end, so the optimised poses of
    // the kept scans are used too.
    let tmp = tempfile::tempdir().unwrap();
    let log = maps("loop").join("log.clf.gz");
    let run = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        map_into(
            &out,
            &[&["--seed", "3", "--particles", "2"][..], extra].concat(),
            &log,
        );
        out
    };
    let memory = run("memory", &["-q"]);
    let streamed = run("streamed", &["--scan-memory", "0", "-j", "1"]);
    let streamed2 = run("streamed2", &["-q", "--scan-memory", "0", "-j", "2"]);
    let stats = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("stats.json")).unwrap()).unwrap()
    };
    assert_eq!(stats(&memory)["scans_in_memory"], true);
    assert_eq!(stats(&streamed)["scans_in_memory"], false);
    assert!(
        stats(&memory)["backend"]["closures_accepted"]
            .as_u64()
            .unwrap()
            > 0,
        "the test needs a run whose back end changed the poses"
    );
    for dir in [&streamed, &streamed2] {
        let files = ["map.pgm", "map.yaml", "map.png", "trajectory.tum"];
        assert_same_files(&memory, dir, &files, "in memory and read again");
        assert_eq!(stats(&memory)["check"], stats(dir)["check"]);
    }
}

#[test]
fn insert_beam_spacing_thins_the_maps_and_zero_or_absent_leaves_them_as_they_were() {
    let tmp = tempfile::tempdir().unwrap();
    let log = short_office_log(tmp.path(), 1600);
    let run = |name: &str, args: &[&str]| {
        let out = tmp.path().join(name);
        let mut all = vec!["-q", "-p", "4", "--no-check"];
        all.extend_from_slice(args);
        map_into(&out, &all, &log);
        out
    };
    let default = run("default", &[]);
    let zero = run("zero", &["--insert-beam-spacing", "0"]);
    assert_same_files(&default, &zero, &["trajectory.tum", "map.pgm"], "spacing 0");
    let thinned = run("thinned", &["--insert-beam-spacing", "1"]);
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_ne!(
        read(&default, "map.pgm"),
        read(&thinned, "map.pgm"),
        "one cell of spacing leaves the office's close returns out of the map"
    );
    // The config key is the flag.
    let cfg = tmp.path().join("thin.toml");
    std::fs::write(&cfg, "insert_beam_spacing_cells = 1.0\n").unwrap();
    let keyed = run("keyed", &["--config", cfg.to_str().unwrap()]);
    assert_same_files(
        &thinned,
        &keyed,
        &["trajectory.tum", "map.pgm"],
        "config key",
    );
    // A spacing out of range is refused, naming the flag.
    gridslam()
        .args(["map", "-q", "-o"])
        .arg(tmp.path().join("bad"))
        .arg("--insert-beam-spacing=-1")
        .arg(&log)
        .assert()
        .failure()
        .stderr(predicates::str::contains("--insert-beam-spacing"));
}

/// A log of `beams` readings over 180° per scan (FLASER: 1,081 are 0.17° apart, 181 are
/// 1°), the robot driving 0.2 m a scan before a toothed wall 2.5–3 m away; `keep` picks the
/// readings of the 1,081-beam laser the log holds.
fn toothed_wall_log(path: &Path, keep: impl Fn(usize) -> bool) {
    let mut text = String::new();
    for k in 0..12 {
        let x = 0.2 * k as f64;
        let ranges: Vec<String> = (0..1081)
            .filter(|&i| keep(i))
            .map(|i| format!("{:.2}", 2.5 + 0.01 * (i % 50) as f64))
            .collect();
        let t = 1.0 + k as f64;
        text.push_str(&format!(
            "FLASER {} {} {x} 0 0 {x} 0 0 {t} host {t}\n",
            ranges.len(),
            ranges.join(" ")
        ));
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn a_dense_laser_is_mapped_one_beam_a_degree_and_warned_about_only_when_told_to_map_all() {
    let tmp = tempfile::tempdir().unwrap();
    let dense = tmp.path().join("dense.clf");
    toothed_wall_log(&dense, |_| true);
    // The same scans as a 1° laser: every 6th reading.
    let one_degree = tmp.path().join("one_degree.clf");
    toothed_wall_log(&one_degree, |i| i % 6 == 0);
    let run = |name: &str, args: &[&str], log: &Path| {
        let out = tmp.path().join(name);
        let done = gridslam()
            // The largest reading repeats on every scan, but it is no "no return" marker.
            .args([
                "map",
                "-q",
                "-p",
                "2",
                "--force",
                "--max-range",
                "81.83",
                "-o",
            ])
            .arg(&out)
            .args(args)
            .arg(log)
            .assert()
            .success();
        let warned = String::from_utf8_lossy(&done.get_output().stderr)
            .contains("leave --min-beam-spacing at its default");
        let stats: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap())
                .unwrap();
        (out, warned, stats["beam_stride"].as_u64())
    };
    let poses = |dir: &Path| -> Vec<f64> {
        std::fs::read_to_string(dir.join("trajectory.tum"))
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#'))
            .flat_map(|l| l.split_whitespace().map(|v| v.parse::<f64>().unwrap()))
            .collect()
    };
    let (default, warned, stride) = run("default", &[], &dense);
    assert!(!warned, "the default maps one beam a degree");
    assert_eq!(stride, Some(6));
    // One beam a degree is the 1° laser's run: the same poses (to the last digit but for
    // the angle increment's rounding, 1/6° times 6 against 1°) and the same map.
    let (one, _, one_stride) = run("one", &[], &one_degree);
    assert_eq!(one_stride, Some(1));
    let (a, b) = (poses(&default), poses(&one));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-6, "{x} against {y}");
    }
    let map = |dir: &Path| std::fs::read(dir.join("map.pgm")).unwrap();
    assert_eq!(map(&default), map(&one));
    // Read again from the file for each pass, the scans are decimated alike.
    let (streamed, _, _) = run("streamed", &["--scan-memory", "0"], &dense);
    for f in ["trajectory.tum", "map.pgm"] {
        assert_eq!(
            std::fs::read(default.join(f)).unwrap(),
            std::fs::read(streamed.join(f)).unwrap(),
            "{f}"
        );
    }
    // The check of a given trajectory sees the same beams.
    let checked = |name: &str, log: &Path, tum: &Path| {
        let out = tmp.path().join(name);
        gridslam()
            .args(["map", "-q", "--force", "--max-range", "81.83", "-o"])
            .arg(&out)
            .arg("--check-only")
            .arg(tum)
            .arg(log)
            .assert()
            .success();
        map(&out)
    };
    let tum = default.join("trajectory.tum");
    assert_eq!(
        checked("check_dense", &dense, &tum),
        checked("check_one", &one_degree, &tum)
    );
    // Every beam: other maps, and the warning.
    let (every, warned, stride) = run("every", &["--min-beam-spacing", "0"], &dense);
    assert!(warned, "0.17° apart, every beam mapped");
    assert_eq!(stride, Some(1));
    assert_ne!(map(&every), map(&default));
    let (_, warned, _) = run(
        "thinned",
        &["--min-beam-spacing", "0", "--insert-beam-spacing", "1"],
        &dense,
    );
    assert!(!warned, "every beam matched, the inserted ones thinned");
    let office = short_office_log(tmp.path(), 400);
    let (_, warned, stride) = run("office", &[], &office);
    assert!(!warned, "the office's 1° laser");
    assert_eq!(stride, Some(1));
    gridslam()
        .args(["map", "-q", "--min-beam-spacing=-1", "-o"])
        .arg(tmp.path().join("bad"))
        .arg(&dense)
        .assert()
        .failure()
        .stderr(predicates::str::contains("--min-beam-spacing"));
}

#[test]
fn an_existing_output_directory_needs_force() {
    let tmp = tempfile::tempdir().unwrap();
    let log = short_office_log(tmp.path(), 200);
    let out = tmp.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("mine.txt"), "keep").unwrap();
    gridslam()
        .args(["map", "-q", "-o"])
        .arg(&out)
        .arg(&log)
        .assert()
        .failure()
        .stderr(predicate::str::contains("--force"));
    assert!(!out.join("map.pgm").exists());
    gridslam()
        .args(["map", "-q", "--force", "--particles", "2", "-o"])
        .arg(&out)
        .arg(&log)
        .assert()
        .success();
    assert!(out.join("map.pgm").exists());
    assert_eq!(
        std::fs::read_to_string(out.join("mine.txt")).unwrap(),
        "keep"
    );
}

#[test]
fn render_simulate_and_eval_work_on_the_bundled_world() {
    let tmp = tempfile::tempdir().unwrap();
    let office = maps("office");
    // simulate: same seed, same bytes.
    let sim = |name: &str| {
        let out = tmp.path().join(name);
        gridslam()
            .arg("simulate")
            .arg(office.join("world.yaml"))
            .arg("--route")
            .arg(office.join("route.txt"))
            .args(["--seed", "5", "-o"])
            .arg(&out)
            .assert()
            .success();
        out
    };
    let (s1, s2) = (sim("s1"), sim("s2"));
    assert_eq!(
        std::fs::read(s1.join("log.clf.gz")).unwrap(),
        std::fs::read(s2.join("log.clf.gz")).unwrap()
    );
    assert_eq!(
        std::fs::read(s1.join("truth.tum")).unwrap(),
        std::fs::read(s2.join("truth.tum")).unwrap()
    );
    // render with the true poses, then eval map against the world.
    let r = tmp.path().join("render");
    gridslam()
        .arg("render")
        .arg(s1.join("log.clf.gz"))
        .arg("--poses")
        .arg(s1.join("truth.tum"))
        .arg("-o")
        .arg(&r)
        .assert()
        .success();
    let out = gridslam()
        .args(["eval", "map", "--json"])
        .arg(r.join("map.yaml"))
        .arg(office.join("world.yaml"))
        .assert()
        .success();
    let q: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert!(
        q["precision"].as_f64().unwrap() > 0.95 && q["recall"].as_f64().unwrap() > 0.95,
        "{q}"
    );
    // eval map --align: the same log rendered from the truth turned by 2° about its first
    // pose (a map whose first heading was off) loses walls in the frames as they are, and
    // scores as the true render once aligned by the two trajectories.
    let truth = gridslam::export::read_tum(&s1.join("truth.tum")).unwrap();
    let first = truth[0].pose;
    let turn = first
        .compose(gridslam::geometry::Pose2::new(0.0, 0.0, 2f64.to_radians()))
        .compose(first.inverse());
    let turned: Vec<_> = truth
        .iter()
        .map(|p| gridslam::export::StampedPose {
            timestamp_s: p.timestamp_s,
            pose: turn.compose(p.pose),
        })
        .collect();
    let turned_path = tmp.path().join("turned.tum");
    gridslam::export::write_tum(&turned_path, &turned).unwrap();
    let rt = tmp.path().join("render_turned");
    gridslam()
        .arg("render")
        .arg(s1.join("log.clf.gz"))
        .arg("--poses")
        .arg(&turned_path)
        .arg("-o")
        .arg(&rt)
        .assert()
        .success();
    let f1_of = |extra: &[&std::path::Path]| {
        let out = gridslam()
            .args(["eval", "map", "--json"])
            .arg(rt.join("map.yaml"))
            .arg(office.join("world.yaml"))
            .args(extra)
            .assert()
            .success();
        let q: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
        q["f1"].as_f64().unwrap()
    };
    let as_is = f1_of(&[]);
    let align = std::path::Path::new("--align");
    let aligned = f1_of(&[align, &turned_path, &s1.join("truth.tum")]);
    assert!(
        as_is < 0.8,
        "turned map in the frames as they are: F1 {as_is}"
    );
    assert!(aligned > 0.95, "turned map aligned: F1 {aligned}");
    // eval trajectory: the truth against itself is exact.
    let out = gridslam()
        .args(["eval", "trajectory", "--json"])
        .arg(s1.join("truth.tum"))
        .arg(s1.join("truth.tum"))
        .assert()
        .success();
    let t: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert!(t["ate"]["rmse_m"].as_f64().unwrap() < 1e-9);
    assert!(
        (t["ate"]["scale"].as_f64().unwrap() - 1.0).abs() < 1e-12,
        "{t}"
    );
    assert!(
        t["ate"]["similarity_rmse_m"].as_f64().unwrap() < 1e-9,
        "{t}"
    );
    // eval relations: relations made from the truth itself give zero error.
    let truth = gridslam::export::read_tum(&s1.join("truth.tum")).unwrap();
    let mut rel = String::new();
    for w in truth.windows(5).step_by(50) {
        let d = w[0].pose.between(w[4].pose);
        rel.push_str(&format!(
            "{} {} {} {} 0 0 0 {}\n",
            w[0].timestamp_s, w[4].timestamp_s, d.x, d.y, d.theta
        ));
    }
    let rel_path = tmp.path().join("truth.relations");
    std::fs::write(&rel_path, rel).unwrap();
    gridslam()
        .args(["eval", "relations"])
        .arg(s1.join("truth.tum"))
        .arg(&rel_path)
        .assert()
        .success()
        .stdout(
            predicate::str::contains("0 unmatched").or(predicate::str::contains("unmatched 0")),
        );
}

#[test]
fn info_reports_the_message_counts() {
    gridslam()
        .arg("info")
        .arg(maps("office").join("log.clf.gz"))
        .assert()
        .success()
        .stdout(predicate::str::contains("1513"));
}

#[test]
fn errors_name_the_file_line_or_flag() {
    let tmp = tempfile::tempdir().unwrap();
    gridslam()
        .args(["map", "-q", "-o"])
        .arg(tmp.path().join("o1"))
        .arg(tmp.path().join("missing.clf"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("missing.clf"));
    // The operating system's reason once, not once per level of the error's chain.
    let out = gridslam()
        .args(["eval", "trajectory"])
        .arg(tmp.path().join("missing.tum"))
        .arg(tmp.path().join("missing_too.tum"))
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    let os_reason = std::fs::File::open(tmp.path().join("missing.tum"))
        .unwrap_err()
        .to_string();
    assert!(stderr.contains("missing.tum"), "{stderr}");
    assert_eq!(stderr.matches(os_reason.as_str()).count(), 1, "{stderr}");
    let bad = tmp.path().join("bad.clf");
    std::fs::write(
        &bad,
        "ODOM 0 0 0 0 0 0 1.0 h 0\nFLASER 3 1.0 x 1.0 0 0 0 0 0 0 1.0 h 0\n",
    )
    .unwrap();
    gridslam()
        .args(["map", "-q", "-o"])
        .arg(tmp.path().join("o2"))
        .arg(&bad)
        .assert()
        .failure()
        .stderr(predicate::str::contains("line 2"));
    let log = short_office_log(tmp.path(), 50);
    // A flag's bad value names the flag, and what it must be or its config key.
    for (k, (flag, value, also)) in [
        ("--particles", "0", "--particles"),
        ("--resample-threshold", "1.5", "(0, 1]"),
        ("--hit-probability", "0.4", "sensor.hit_probability"),
        ("--refine-passes", "11", "refine.passes"),
        (
            "--relocalisation-lost-fit",
            "0",
            "backend.relocalisation_lost_fit",
        ),
        ("--wide-looks", "0", "[1, 10]"),
    ]
    .into_iter()
    .enumerate()
    {
        gridslam()
            .args(["map", "-q", flag, value, "-o"])
            .arg(tmp.path().join(format!("o{}", k + 3)))
            .arg(&log)
            .assert()
            .failure()
            .stderr(predicate::str::contains(flag).and(predicate::str::contains(also)));
    }
}

#[test]
fn ctrl_c_mid_run_leaves_no_output_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let bin = assert_cmd::cargo::cargo_bin("gridslam");
    let child = std::process::Command::new(bin)
        .args(["map", "-q", "--particles", "200", "-o"])
        .arg(&out)
        .arg(maps("loop").join("log.clf.gz"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success(),
        "an interrupted run must fail: {stderr}"
    );
    assert!(stderr.contains("interrupted"), "{stderr}");
    let left: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
}

#[test]
fn a_full_disk_is_a_clear_error_and_leaves_no_partial_file() {
    // A 64 KiB tmpfs stands in for a full disk. Mounting needs root (CI runs as root);
    // elsewhere the unit test of the atomic writer covers the error mapping.
    let tmp = tempfile::tempdir().unwrap();
    let mnt = tmp.path().join("tiny");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&mnt)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (not root?)");
        return;
    }
    let log = short_office_log(tmp.path(), 1500);
    let out = mnt.join("out");
    let result = gridslam()
        .args(["map", "-q", "--particles", "2", "-o"])
        .arg(&out)
        .arg(&log)
        .assert();
    let left: Vec<String> = std::fs::read_dir(&out)
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    result
        .failure()
        .stderr(predicate::str::contains("disk full"));
    assert!(
        left.iter()
            .all(|f| !f.starts_with(".tmp") && f != "map.pgm"),
        "partial files left: {left:?}"
    );
}

#[test]
fn sweep_shards_merge_into_the_whole_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let log = short_office_log(tmp.path(), 800);
    let office = maps("office");
    for k in ["1/2", "2/2"] {
        gridslam()
            .arg("sweep")
            .arg(&log)
            .args([
                "-q",
                "--particles",
                "1,3",
                "--seeds",
                "2",
                "--shard",
                k,
                "--ground-truth",
            ])
            .arg(office.join("truth.tum"))
            .arg("--true-map")
            .arg(office.join("world.yaml"))
            .arg("-o")
            .arg(tmp.path().join(k.replace('/', "of")))
            .assert()
            .success();
    }
    let merged = tmp.path().join("merged");
    gridslam()
        .args(["sweep", "merge"])
        .arg(tmp.path().join("1of2/sweep.json"))
        .arg(tmp.path().join("2of2/sweep.json"))
        .arg("-o")
        .arg(&merged)
        .assert()
        .success()
        .stdout(predicate::str::contains("smallest particle count"));
    let csv = std::fs::read_to_string(merged.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4, "header and four runs:\n{csv}");
    let md = std::fs::read_to_string(merged.join("sweep.md")).unwrap();
    assert!(md.contains("| 1 | 2 |") && md.contains("| 3 | 2 |"), "{md}");
    let png = image::open(merged.join("sweep.png")).unwrap();
    assert!(png.width() > 500);
    // A shard alone is an incomplete sweep: merge says which shard is missing.
    gridslam()
        .args(["sweep", "merge"])
        .arg(tmp.path().join("1of2/sweep.json"))
        .arg("-o")
        .arg(tmp.path().join("m2"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("shard 2/2"));
}

#[test]
fn skip_bad_lines_maps_around_a_malformed_line_and_counts_it() {
    let tmp = tempfile::tempdir().unwrap();
    let log = short_office_log(tmp.path(), 400);
    let mut text = std::fs::read_to_string(&log).unwrap();
    text.push_str("FLASER 180 1.0 2.0 oops\n");
    let bad = tmp.path().join("bad.clf");
    std::fs::write(&bad, &text).unwrap();
    gridslam()
        .args(["map", "-q", "--particles", "2", "-o"])
        .arg(tmp.path().join("strict"))
        .arg(&bad)
        .assert()
        .failure()
        .stderr(predicate::str::contains("bad.clf").and(predicate::str::contains("line")));
    let out = tmp.path().join("lenient");
    gridslam()
        .args(["map", "-q", "--particles", "2", "--skip-bad-lines", "-o"])
        .arg(&out)
        .arg(&bad)
        .assert()
        .success();
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    assert_eq!(stats["log_stats"]["bad_lines"], 1, "{}", stats["log_stats"]);
}

#[test]
fn a_closed_stdout_pipe_ends_quietly_instead_of_panicking() {
    // As in `gridslam info LOG | head -0`: the reader is gone before gridslam writes.
    let bin = assert_cmd::cargo::cargo_bin("gridslam");
    let mut child = std::process::Command::new(bin)
        .arg("info")
        .arg(maps("office").join("log.clf.gz"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(out.status.success(), "{stderr}");
}

fn test_data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

#[test]
fn map_of_a_ros_bag_writes_the_carmen_runs_map_and_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let mut outputs = Vec::new();
    for (i, input) in [
        "office_short.clf",
        "office_tf_mcap",
        "office_tf.bag",
        "office_tf_db3",
    ]
    .iter()
    .enumerate()
    {
        let out = tmp.path().join(format!("out{i}"));
        gridslam()
            .args(["map", "-q", "--particles", "5", "-o"])
            .arg(&out)
            .arg(test_data(input))
            .assert()
            .success();
        let traj = std::fs::read(out.join("trajectory.tum")).unwrap();
        let map = std::fs::read(out.join("map.pgm")).unwrap();
        outputs.push((input, traj, map));
    }
    let (_, traj0, map0) = &outputs[0];
    for (input, traj, map) in &outputs[1..] {
        assert!(
            traj == traj0,
            "{input}: trajectory differs from the CARMEN run's"
        );
        assert!(map == map0, "{input}: map differs from the CARMEN run's");
    }
}

#[test]
fn convert_moves_a_log_to_mcap_and_back_and_info_lists_the_bag() {
    let tmp = tempfile::tempdir().unwrap();
    let mcap = tmp.path().join("office.mcap");
    let clf = tmp.path().join("back.clf");
    gridslam()
        .arg("convert")
        .arg(test_data("office_short.clf"))
        .arg("-o")
        .arg(&mcap)
        .assert()
        .success()
        .stdout(predicate::str::contains("wrote 300 scans"));
    gridslam().arg("info").arg(&mcap).assert().success().stdout(
        predicate::str::contains("ROS 2 MCAP")
            .and(predicate::str::contains("/scan"))
            .and(predicate::str::contains("sensor_msgs/LaserScan"))
            .and(predicate::str::contains("300 messages"))
            .and(predicate::str::contains("base_link -> laser (/tf_static)"))
            .and(predicate::str::contains("odom -> base_link (/tf, 300)")),
    );
    gridslam()
        .arg("convert")
        .arg(&mcap)
        .arg("-o")
        .arg(&clf)
        .assert()
        .success();
    // An existing output needs --force.
    gridslam()
        .arg("convert")
        .arg(&mcap)
        .arg("-o")
        .arg(&clf)
        .assert()
        .failure()
        .stderr(predicate::str::contains("--force"));
    let opts = Default::default();
    let (a, _, _) = gridslam::log::read_all(&test_data("office_short.clf"), &opts).unwrap();
    let (b, _, _) = gridslam::log::read_all(&clf, &opts).unwrap();
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(format!("{:?}", x.ranges), format!("{:?}", y.ranges));
        assert!(x.odometry.between(y.odometry).translation_norm() < 1e-12);
    }
}

#[test]
fn bags_read_again_from_the_file_map_as_the_ones_held_in_memory() {
    // One bag of each format (ROS 1 bz2 chunks, an MCAP and an SQLite bag directory), mapped
    // with its scans held in memory and read again for every pass.
    let tmp = tempfile::tempdir().unwrap();
    for bag in ["office_tf.bag", "office_tf_mcap", "office_tf_db3"] {
        let run = |name: &str, extra: &[&str]| {
            let out = tmp.path().join(format!("{bag}-{name}"));
            map_into(
                &out,
                &[&["-q", "--seed", "1", "--particles", "3"][..], extra].concat(),
                &test_data(bag),
            );
            out
        };
        let memory = run("memory", &[]);
        let streamed = run("streamed", &["--scan-memory", "0"]);
        let stats = |dir: &Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(dir.join("stats.json")).unwrap()).unwrap()
        };
        assert_eq!(stats(&memory)["scans_in_memory"], true, "{bag}");
        assert_eq!(stats(&streamed)["scans_in_memory"], false, "{bag}");
        assert_eq!(
            stats(&memory)["log_stats"],
            stats(&streamed)["log_stats"],
            "{bag}"
        );
        assert_eq!(stats(&memory)["check"], stats(&streamed)["check"], "{bag}");
        let files = ["map.pgm", "map.yaml", "trajectory.tum"];
        assert_same_files(&memory, &streamed, &files, bag);
    }
}

#[test]
fn convert_of_a_log_read_again_from_the_file_writes_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let convert = |input: &Path, out: &str, extra: &[&str]| {
        let path = tmp.path().join(out);
        gridslam()
            .arg("convert")
            .arg(input)
            .arg("-o")
            .arg(&path)
            .args(extra)
            .assert()
            .success()
            .stdout(predicate::str::contains("wrote 300 scans"));
        std::fs::read(&path).unwrap()
    };
    let log = test_data("office_short.clf");
    let held = convert(&log, "held.mcap", &[]);
    let streamed = convert(&log, "streamed.mcap", &["--scan-memory", "0"]);
    assert!(held == streamed, "CARMEN -> MCAP differs when read again");
    let mcap = tmp.path().join("held.mcap");
    let back_held = convert(&mcap, "held.clf", &[]);
    let back_streamed = convert(&mcap, "streamed.clf", &["--scan-memory", "0"]);
    assert!(
        back_held == back_streamed,
        "MCAP -> CARMEN differs when read again"
    );
    // A log that does not read leaves no output behind.
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    let bad = lines.len() / 2;
    lines[bad] = "FLASER 3 x";
    let broken = tmp.path().join("broken.clf");
    std::fs::write(&broken, lines.join("\n")).unwrap();
    let out = tmp.path().join("broken.mcap");
    gridslam()
        .arg("convert")
        .arg(&broken)
        .arg("-o")
        .arg(&out)
        .assert()
        .failure()
        .stderr(predicate::str::contains("broken.clf"));
    assert!(!out.exists());
}

#[test]
fn bag_flags_with_bad_values_are_errors_naming_the_flag() {
    for (flag, value, says) in [
        ("--laser-pose", "1,2", "--laser-pose is '1,2'"),
        ("--max-odometry-gap", "0", "--max-odometry-gap is 0"),
        (
            "--scan-topic",
            "/nope",
            "no topic /nope (given by --scan-topic)",
        ),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        gridslam()
            .args(["map", "-q", flag, value, "-o"])
            .arg(tmp.path().join("out"))
            .arg(test_data("office_tf.bag"))
            .assert()
            .failure()
            .stderr(predicate::str::contains(says));
    }
}

#[test]
fn map_ends_with_the_check_line_and_check_only_checks_a_given_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let log = short_office_log(tmp.path(), 1200);
    gridslam()
        .args(["map", "-q", "--particles", "4", "-o"])
        .arg(&out)
        .arg(&log)
        .assert()
        .success()
        .stderr(predicate::str::is_match("map check: [0-9.]+ % of beams agree; ").unwrap());
    // The check is per scan, aligned with the trajectory's rows.
    let rows: Vec<String> = std::fs::read_to_string(out.join("trajectory.tum"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split(' ').next().unwrap().to_string())
        .collect();
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    let scans = stats["check"]["scans"].as_array().unwrap();
    assert_eq!(scans.len(), rows.len());
    let t0: f64 = rows[0].parse().unwrap();
    assert!((scans[0]["timestamp_s"].as_f64().unwrap() - t0).abs() < 1e-6);
    assert!(stats["timings"]["check_s"].as_f64().unwrap() >= 0.0);

    // The same trajectory checked on its own gives the same verdict.
    let again = tmp.path().join("again");
    gridslam()
        .args(["map", "-q", "--check-only"])
        .arg(out.join("trajectory.tum"))
        .arg("-o")
        .arg(&again)
        .arg(&log)
        .assert()
        .success()
        .stderr(predicate::str::contains("map check: "));
    let check: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(again.join("check.json")).unwrap()).unwrap();
    assert_eq!(check["scans"].as_array().unwrap().len(), rows.len());
    assert_eq!(check["stretches"], stats["check"]["stretches"]);
    assert!(again.join("map.png").exists() && !again.join("trajectory.tum").exists());

    // --no-check leaves the check out.
    gridslam()
        .args([
            "map",
            "-q",
            "--no-check",
            "--particles",
            "2",
            "--force",
            "-o",
        ])
        .arg(&out)
        .arg(&log)
        .assert()
        .success()
        .stderr(predicate::str::contains("map check").not());
}
