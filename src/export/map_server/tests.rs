use super::*;
use std::fs;

const YAML: &str = "image: map.pgm\nresolution: 0.05\norigin: [-1.25, 3.5, 0.0]\n\
                    negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

/// A 5×3 map with all three states, no two rows alike.
fn sample_map() -> OccupancyImage {
    let mut m = OccupancyImage::new(5, 3, 0.05, -1.25, 3.5, CellState::Unknown);
    for col in 0..5 {
        m.set(col, 0, CellState::Free);
    }
    m.set(0, 2, CellState::Occupied);
    m.set(4, 1, CellState::Occupied);
    m.set(2, 1, CellState::Free);
    m
}

fn write_pgm_file(dir: &Path, name: &str, header: &str, pixels: &[u8]) {
    let mut bytes = header.as_bytes().to_vec();
    bytes.extend_from_slice(pixels);
    fs::write(dir.join(name), bytes).unwrap();
}

#[test]
fn saved_map_loads_back_with_same_cells_resolution_and_origin() {
    let dir = tempfile::tempdir().unwrap();
    let (pgm, yaml) = (dir.path().join("map.pgm"), dir.path().join("map.yaml"));
    let mut map = sample_map();
    map.resolution_m = 0.1 + 0.2; // needs all 17 digits
    map.origin_x_m = -1.0 / 3.0;
    save_map(&map, &pgm, &yaml).unwrap();
    let back = load_map(&yaml).unwrap();
    assert_eq!(back, map);
    assert_eq!(back.count(CellState::Occupied), 2);
}

#[test]
fn saved_yaml_follows_map_saver() {
    let dir = tempfile::tempdir().unwrap();
    let (pgm, yaml) = (dir.path().join("map.pgm"), dir.path().join("map.yaml"));
    save_map(&sample_map(), &pgm, &yaml).unwrap();
    let text = fs::read_to_string(&yaml).unwrap();
    for line in [
        "image: map.pgm",
        "resolution: 0.05",
        "origin: [-1.25, 3.5, 0]",
        "negate: 0",
        "occupied_thresh: 0.65",
        "free_thresh: 0.196",
        "mode: trinary",
    ] {
        assert!(
            text.lines().any(|l| l == line),
            "missing {line:?} in\n{text}"
        );
    }
}

#[test]
fn saved_pgm_is_p5_with_top_row_first_and_map_saver_values() {
    let dir = tempfile::tempdir().unwrap();
    let (pgm, yaml) = (dir.path().join("map.pgm"), dir.path().join("map.yaml"));
    save_map(&sample_map(), &pgm, &yaml).unwrap();
    let bytes = fs::read(&pgm).unwrap();
    assert!(bytes.starts_with(b"P5\n"));
    let pixels = &bytes[bytes.len() - 15..];
    // top row (row 2): occupied then unknown; middle; bottom all free
    assert_eq!(&pixels[..5], &[0, 205, 205, 205, 205]);
    assert_eq!(&pixels[5..10], &[205, 205, 254, 205, 0]);
    assert_eq!(&pixels[10..], &[254; 5]);
    assert!(String::from_utf8_lossy(&bytes).contains("\n5 3\n255\n"));
}

#[test]
fn pgm_in_a_subdirectory_is_named_relative_to_the_yaml() {
    let dir = tempfile::tempdir().unwrap();
    fs::create_dir(dir.path().join("img")).unwrap();
    let pgm = dir.path().join("img").join("m.pgm");
    let yaml = dir.path().join("m.yaml");
    save_map(&sample_map(), &pgm, &yaml).unwrap();
    assert!(fs::read_to_string(&yaml)
        .unwrap()
        .contains("image: img/m.pgm\n"));
    assert_eq!(load_map(&yaml).unwrap(), sample_map());
    // Elsewhere: absolute.
    let other = tempfile::tempdir().unwrap();
    let yaml2 = other.path().join("m.yaml");
    save_map(&sample_map(), &pgm, &yaml2).unwrap();
    let text = fs::read_to_string(&yaml2).unwrap();
    assert!(
        text.contains(&format!("image: {}", pgm.display())),
        "{text}"
    );
    assert_eq!(load_map(&yaml2).unwrap(), sample_map());
}

#[test]
fn save_rejects_inconsistent_image_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (pgm, yaml) = (dir.path().join("map.pgm"), dir.path().join("map.yaml"));
    let mut map = sample_map();
    map.cells.pop();
    assert!(save_map(&map, &pgm, &yaml)
        .unwrap_err()
        .to_string()
        .contains("holds 14 cells"));
    let mut map = sample_map();
    map.resolution_m = 0.0;
    assert!(save_map(&map, &pgm, &yaml)
        .unwrap_err()
        .to_string()
        .contains("resolution"));
    assert!(!pgm.exists() && !yaml.exists());
}

#[test]
fn image_path_is_relative_to_the_yaml_not_the_working_directory() {
    let dir = tempfile::tempdir().unwrap();
    write_pgm_file(dir.path(), "map.pgm", "P5 2 1 255\n", &[0, 254]);
    fs::write(dir.path().join("map.yaml"), YAML).unwrap();
    let m = load_map(&dir.path().join("map.yaml")).unwrap();
    assert_eq!(m.cells, vec![CellState::Occupied, CellState::Free]);
    assert_eq!(
        (m.resolution_m, m.origin_x_m, m.origin_y_m),
        (0.05, -1.25, 3.5)
    );
    // Absolute image path is used as is.
    let other = tempfile::tempdir().unwrap();
    let abs = dir.path().join("map.pgm");
    let text = YAML.replace("image: map.pgm", &format!("image: '{}'", abs.display()));
    fs::write(other.path().join("a.yaml"), text).unwrap();
    assert_eq!(load_map(&other.path().join("a.yaml")).unwrap(), m);
}

#[test]
fn missing_image_error_names_the_image_and_the_yaml() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("map.yaml");
    fs::write(&yaml, YAML).unwrap();
    let err = load_map(&yaml).unwrap_err();
    assert!(matches!(err, ExportError::MissingImage { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains(&dir.path().join("map.pgm").display().to_string()),
        "{msg}"
    );
    assert!(msg.contains("map.yaml"), "{msg}");
}

#[test]
fn missing_yaml_is_an_io_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let msg = load_map(&dir.path().join("nope.yaml"))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("nope.yaml"), "{msg}");
}

#[test]
fn corrupt_images_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("map.yaml");
    fs::write(&yaml, YAML).unwrap();
    let cases: [(&str, &[u8], &str); 4] = [
        ("P7 2 1 255\n", &[0, 0], "unsupported format"),
        ("P5 200000 200000 255\n", &[], "limit"),
        ("P5 3 3 255\n", &[254, 254, 254, 0], "truncated"),
        ("", &[], "unsupported format"),
    ];
    for (header, pixels, expect) in cases {
        write_pgm_file(dir.path(), "map.pgm", header, pixels);
        let msg = load_map(&yaml).unwrap_err().to_string();
        assert!(
            msg.contains(expect) && msg.contains("map.pgm"),
            "{header:?}: {msg}"
        );
    }
}

#[test]
fn yaml_errors_surface_through_load_map() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("map.yaml");
    write_pgm_file(dir.path(), "map.pgm", "P5 1 1 255\n", &[0]);
    fs::write(&yaml, YAML.replace("resolution: 0.05", "resolution: -1")).unwrap();
    assert!(load_map(&yaml)
        .unwrap_err()
        .to_string()
        .contains("resolution"));
    fs::write(&yaml, [0xff, 0xfe, 0x00, 0x01]).unwrap();
    assert!(load_map(&yaml)
        .unwrap_err()
        .to_string()
        .contains("not UTF-8"));
    fs::write(&yaml, vec![b'#'; 2 << 20]).unwrap();
    assert!(load_map(&yaml)
        .unwrap_err()
        .to_string()
        .contains("larger than"));
}

#[test]
fn negate_and_raw_mode_classify_as_map_server() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("map.yaml");
    write_pgm_file(dir.path(), "map.pgm", "P5 4 1 255\n", &[0, 254, 100, 255]);
    fs::write(&yaml, YAML.replace("negate: 0", "negate: 1")).unwrap();
    use CellState::*;
    assert_eq!(
        load_map(&yaml).unwrap().cells,
        vec![Free, Occupied, Unknown, Occupied]
    );
    fs::write(&yaml, format!("{YAML}mode: raw\n")).unwrap();
    // raw: value = occupancy percent; 100 > 65 occupied, 0 free, >100 unknown
    assert_eq!(
        load_map(&yaml).unwrap().cells,
        vec![Free, Unknown, Occupied, Unknown]
    );
}

#[test]
fn classify_thresholds_are_strict_like_map_server() {
    let y = MapYaml::parse(YAML, Path::new("m.yaml")).unwrap();
    assert_eq!(y.classify(205.0, false), CellState::Unknown); // p = 0.19608 > 0.196
    assert_eq!(y.classify(206.0, false), CellState::Free);
    assert_eq!(y.classify(89.0, false), CellState::Occupied); // p = 0.651
    assert_eq!(y.classify(90.0, false), CellState::Unknown); // p = 0.647
    assert_eq!(y.classify(0.0, true), CellState::Unknown);
    let raw = MapYaml {
        mode: MapMode::Raw,
        ..y
    };
    assert_eq!(raw.classify(65.0, false), CellState::Unknown);
    assert_eq!(raw.classify(66.0, false), CellState::Occupied);
    assert_eq!(raw.classify(19.0, false), CellState::Free);
}

fn save_png(path: &Path, img: image::DynamicImage) {
    img.save_with_format(path, image::ImageFormat::Png).unwrap();
}

#[test]
fn png_grey_rgb_and_alpha_are_read_as_map_server() {
    use CellState::*;
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("map.yaml");
    fs::write(&yaml, YAML.replace("map.pgm", "map.png")).unwrap();
    let png = dir.path().join("map.png");

    // Grey, 2 rows: top row [0, 254], bottom row [205, 254].
    let g = image::GrayImage::from_raw(2, 2, vec![0, 254, 205, 254]).unwrap();
    save_png(&png, g.into());
    assert_eq!(
        load_map(&yaml).unwrap().cells,
        vec![Unknown, Free, Occupied, Free]
    );

    // RGB: channels averaged. (255,0,0) -> 85 -> p 0.667 occupied; (0,255,255) -> 170 unknown.
    let rgb = image::RgbImage::from_raw(3, 1, vec![255, 0, 0, 0, 255, 255, 255, 255, 255]).unwrap();
    save_png(&png, rgb.into());
    assert_eq!(
        load_map(&yaml).unwrap().cells,
        vec![Occupied, Unknown, Free]
    );

    // Grey + alpha: a transparent pixel is unknown, whatever its grey.
    let ga = image::GrayAlphaImage::from_raw(2, 1, vec![0, 0, 0, 255]).unwrap();
    save_png(&png, ga.into());
    assert_eq!(load_map(&yaml).unwrap().cells, vec![Unknown, Occupied]);

    // RGBA, 16-bit grey.
    let rgba = image::RgbaImage::from_raw(2, 1, vec![254, 254, 254, 255, 0, 0, 0, 0]).unwrap();
    save_png(&png, rgba.into());
    assert_eq!(load_map(&yaml).unwrap().cells, vec![Free, Unknown]);
    let g16 = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(2, 1, vec![0u16, 65535]).unwrap();
    save_png(&png, g16.into());
    assert_eq!(load_map(&yaml).unwrap().cells, vec![Occupied, Free]);
}

#[test]
fn truncated_png_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("map.yaml");
    fs::write(&yaml, YAML.replace("map.pgm", "map.png")).unwrap();
    let png = dir.path().join("map.png");
    let g = image::GrayImage::from_raw(64, 64, (0..4096).map(|i| (i * 7 % 256) as u8).collect())
        .unwrap();
    save_png(&png, g.into());
    let bytes = fs::read(&png).unwrap();
    fs::write(&png, &bytes[..bytes.len() / 2]).unwrap();
    let msg = load_map(&yaml).unwrap_err().to_string();
    assert!(msg.contains("map.png"), "{msg}");
}

#[test]
fn tiny_png_claiming_a_huge_raster_is_refused_before_decoding() {
    // A valid 8×8 PNG whose header is patched to claim 7000×7000 16-bit RGBA (392 MB).
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("map.yaml");
    fs::write(&yaml, YAML.replace("map.pgm", "map.png")).unwrap();
    let png = dir.path().join("map.png");
    save_png(&png, image::DynamicImage::new_rgba16(8, 8));
    let mut bytes = fs::read(&png).unwrap();
    assert_eq!(&bytes[12..16], b"IHDR");
    bytes[16..20].copy_from_slice(&7000u32.to_be_bytes());
    bytes[20..24].copy_from_slice(&7000u32.to_be_bytes());
    let mut crc = flate2::Crc::new();
    crc.update(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.sum().to_be_bytes());
    fs::write(&png, &bytes).unwrap();
    let msg = load_map(&yaml).unwrap_err().to_string();
    assert!(
        msg.contains("map.png") && msg.to_lowercase().contains("limit"),
        "{msg}"
    );
}
