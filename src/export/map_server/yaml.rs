//! The flat YAML subset map_server's map files use: one `key: value` per line, `#` comments,
//! plain or quoted scalars, and a flow list for `origin`.
//!
//! This is deliberately not a YAML library (serde_yaml is unmaintained): it accepts what
//! `map_saver`, nav2 and hand-written map files contain and rejects anything it cannot read
//! with the line number, rather than guessing.

use super::{MapMode, MapYaml};
use crate::export::error::ExportError;
use std::path::Path;

/// Keys gridslam reads; every other top-level key is ignored (with its nested lines).
const KNOWN_KEYS: &[&str] = &[
    "image",
    "resolution",
    "origin",
    "negate",
    "occupied_thresh",
    "free_thresh",
    "mode",
];

/// One known key's raw value and where it was.
#[derive(Clone, Copy)]
struct Entry<'a> {
    value: &'a str,
    line: usize,
}

/// Parses a map_server YAML file's text; `path` is used in error messages only.
pub(super) fn parse(text: &str, path: &Path) -> Result<MapYaml, ExportError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut entries: [Option<Entry>; KNOWN_KEYS.len()] = [None; KNOWN_KEYS.len()];
    // Index into KNOWN_KEYS of the key on the last top-level line (None: unknown key).
    let mut last_key: Option<Option<usize>> = None;

    for (i, raw_line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw_line.strip_suffix('\r').unwrap_or(raw_line);
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        if trimmed == "---" || trimmed == "..." {
            continue; // document markers
        }
        if line.starts_with([' ', '\t']) {
            // A nested or continued value: skipped under unknown keys, refused under ours.
            match last_key {
                Some(None) => continue,
                Some(Some(k)) => {
                    return Err(ExportError::syntax(
                        path,
                        line_no,
                        format!(
                            "indented line under '{}': multi-line values are not supported; \
                             write it on one line, e.g. 'origin: [x, y, yaw]'",
                            KNOWN_KEYS[k]
                        ),
                    ))
                }
                None => {
                    return Err(ExportError::syntax(
                        path,
                        line_no,
                        "indented line before any key; expected 'key: value'",
                    ))
                }
            }
        }
        let (key, value) = split_key_value(line).ok_or_else(|| {
            ExportError::syntax(
                path,
                line_no,
                format!("expected 'key: value', found '{}'", shorten(trimmed)),
            )
        })?;
        let key = unquote_key(key);
        let value = strip_comment(value).trim();
        match KNOWN_KEYS.iter().position(|k| *k == key) {
            Some(k) => {
                if let Some(first) = entries[k] {
                    return Err(ExportError::syntax(
                        path,
                        line_no,
                        format!("key '{key}' appears twice (first on line {})", first.line),
                    ));
                }
                entries[k] = Some(Entry {
                    value,
                    line: line_no,
                });
                last_key = Some(Some(k));
            }
            None => last_key = Some(None),
        }
    }

    let get = |key: &'static str| -> Option<Entry> {
        KNOWN_KEYS
            .iter()
            .position(|k| *k == key)
            .and_then(|k| entries[k])
    };
    let require = |key: &'static str| -> Result<Entry, ExportError> {
        get(key).ok_or(ExportError::MissingKey {
            path: path.to_path_buf(),
            key,
        })
    };

    let image_entry = require("image")?;
    let image = scalar_string(image_entry, path)?;
    if image.is_empty() {
        return Err(ExportError::syntax(
            path,
            image_entry.line,
            "'image' is empty; give the map image's file name",
        ));
    }
    let yaml = MapYaml {
        image,
        resolution_m: number(require("resolution")?, "resolution", path)?,
        origin: origin(require("origin")?, path)?,
        negate: match get("negate") {
            Some(e) => boolean(e, "negate", path)?,
            None => false,
        },
        occupied_thresh: number(require("occupied_thresh")?, "occupied_thresh", path)?,
        free_thresh: number(require("free_thresh")?, "free_thresh", path)?,
        mode: match get("mode") {
            Some(e) => mode(e, path)?,
            None => MapMode::Trinary,
        },
    };
    yaml.validate(path)?;
    Ok(yaml)
}

/// Renders `yaml` as map_server YAML text. Floats use Rust's shortest round-trip form.
pub(super) fn render(yaml: &MapYaml) -> String {
    let [x, y, yaw] = yaml.origin;
    format!(
        "image: {}\nresolution: {}\norigin: [{}, {}, {}]\nnegate: {}\n\
         occupied_thresh: {}\nfree_thresh: {}\nmode: {}\n",
        quote_if_needed(&yaml.image),
        num(yaml.resolution_m),
        num(x),
        num(y),
        num(yaw),
        u8::from(yaml.negate),
        num(yaml.occupied_thresh),
        num(yaml.free_thresh),
        yaml.mode.as_str(),
    )
}

/// A float in its shortest round-trip decimal form, with `-0` written as `0`.
fn num(v: f64) -> String {
    format!("{}", v + 0.0)
}

/// `key: value` split at the first colon followed by a blank or the end of the line.
fn split_key_value(line: &str) -> Option<(&str, &str)> {
    let bytes = line.as_bytes();
    let mut in_quote: Option<u8> = None;
    for (i, &b) in bytes.iter().enumerate() {
        match in_quote {
            Some(q) if b == q => in_quote = None,
            Some(_) => {}
            None if (b == b'"' || b == b'\'') && i == 0 => in_quote = Some(b),
            None if b == b':' => {
                let next = bytes.get(i + 1).copied();
                if matches!(next, None | Some(b' ') | Some(b'\t')) {
                    let key = line[..i].trim();
                    return (!key.is_empty()).then(|| (key, &line[i + 1..]));
                }
            }
            None => {}
        }
    }
    None
}

fn unquote_key(key: &str) -> &str {
    for q in ['"', '\''] {
        if let Some(inner) = key.strip_prefix(q).and_then(|k| k.strip_suffix(q)) {
            return inner;
        }
    }
    key
}

/// The value without a trailing `# comment`: a `#` at the start or after a blank, outside a
/// quoted scalar (a quote only opens a scalar at the start of the value).
fn strip_comment(value: &str) -> &str {
    let bytes = value.as_bytes();
    let start = bytes.iter().position(|b| !matches!(b, b' ' | b'\t'));
    let mut i = match start {
        Some(s) => s,
        None => return value,
    };
    let quoted = matches!(bytes[i], b'"' | b'\'');
    if let q @ (b'"' | b'\'') = bytes[i] {
        i += 1;
        while i < bytes.len() {
            match bytes[i] {
                b'\\' if q == b'"' => i += 1, // skip the escaped byte
                b'\'' if q == b'\'' && bytes.get(i + 1) == Some(&b'\'') => i += 1,
                b if b == q => break,
                _ => {}
            }
            i += 1;
        }
    }
    let mut prev_blank = !quoted; // a plain scalar starting with '#' is a comment
    while i < bytes.len() {
        let b = bytes[i];
        if b == b'#' && prev_blank {
            return &value[..i];
        }
        prev_blank = b == b' ' || b == b'\t';
        i += 1;
    }
    value
}

/// A scalar as a string: double-quoted (with `\\`, `\"` escapes), single-quoted (`''` for a
/// quote) or plain.
fn scalar_string(e: Entry, path: &Path) -> Result<String, ExportError> {
    let v = e.value;
    let err = |m: &str| ExportError::syntax(path, e.line, m.to_string());
    if let Some(rest) = v.strip_prefix('"') {
        let mut out = String::new();
        let mut chars = rest.chars();
        loop {
            match chars.next() {
                None => return Err(err("unterminated double-quoted string")),
                Some('"') => break,
                Some('\\') => match chars.next() {
                    Some('\\') => out.push('\\'),
                    Some('"') => out.push('"'),
                    Some('/') => out.push('/'),
                    Some('t') => out.push('\t'),
                    Some(' ') => out.push(' '),
                    Some(c) => {
                        return Err(err(&format!(
                            "unsupported escape '\\{c}' in double-quoted string"
                        )))
                    }
                    None => return Err(err("unterminated double-quoted string")),
                },
                Some(c) => out.push(c),
            }
        }
        if !chars.as_str().trim().is_empty() {
            return Err(err("unexpected text after the closing quote"));
        }
        Ok(out)
    } else if let Some(rest) = v.strip_prefix('\'') {
        let mut out = String::new();
        let mut chars = rest.chars().peekable();
        loop {
            match chars.next() {
                None => return Err(err("unterminated single-quoted string")),
                Some('\'') if chars.peek() == Some(&'\'') => {
                    chars.next();
                    out.push('\'');
                }
                Some('\'') => break,
                Some(c) => out.push(c),
            }
        }
        if chars.any(|c| !c.is_whitespace()) {
            return Err(err("unexpected text after the closing quote"));
        }
        Ok(out)
    } else {
        Ok(v.to_string())
    }
}

fn number(e: Entry, key: &str, path: &Path) -> Result<f64, ExportError> {
    parse_number(e.value).ok_or_else(|| {
        ExportError::syntax(
            path,
            e.line,
            format!(
                "'{key}' must be a finite number, found '{}'",
                shorten(e.value)
            ),
        )
    })
}

fn parse_number(s: &str) -> Option<f64> {
    let s = s.trim();
    // Rust's parser also takes "inf"/"nan"/"infinity": not numbers a map can use.
    let v: f64 = s.parse().ok()?;
    v.is_finite().then_some(v)
}

fn origin(e: Entry, path: &Path) -> Result<[f64; 3], ExportError> {
    let err = |m: String| ExportError::syntax(path, e.line, m);
    let inner = e
        .value
        .strip_prefix('[')
        .and_then(|v| v.strip_suffix(']'))
        .ok_or_else(|| {
            err(format!(
                "'origin' must be a list '[x, y, yaw]', found '{}'",
                shorten(e.value)
            ))
        })?;
    let items: Vec<&str> = inner.split(',').collect();
    if items.len() != 3 {
        return Err(err(format!(
            "'origin' must have 3 numbers [x, y, yaw], found {} item(s)",
            items.len()
        )));
    }
    let mut out = [0.0; 3];
    for (slot, (item, name)) in out.iter_mut().zip(items.iter().zip(["x", "y", "yaw"])) {
        *slot = parse_number(item).ok_or_else(|| {
            err(format!(
                "'origin' {name} must be a finite number, found '{}'",
                shorten(item.trim())
            ))
        })?;
    }
    Ok(out)
}

fn boolean(e: Entry, key: &str, path: &Path) -> Result<bool, ExportError> {
    match e.value.to_ascii_lowercase().as_str() {
        "0" | "false" => Ok(false),
        "1" | "true" => Ok(true),
        _ => Err(ExportError::syntax(
            path,
            e.line,
            format!("'{key}' must be 0 or 1, found '{}'", shorten(e.value)),
        )),
    }
}

fn mode(e: Entry, path: &Path) -> Result<MapMode, ExportError> {
    match e.value {
        "trinary" => Ok(MapMode::Trinary),
        "scale" => Ok(MapMode::Scale),
        "raw" => Ok(MapMode::Raw),
        other => Err(ExportError::syntax(
            path,
            e.line,
            format!(
                "'mode' must be trinary, scale or raw, found '{}'",
                shorten(other)
            ),
        )),
    }
}

/// A plain scalar when it is unambiguous, else a double-quoted one.
fn quote_if_needed(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-/+~".contains(c))
        && !s.starts_with(['-', '~']);
    if plain {
        s.to_string()
    } else {
        let mut out = String::from("\"");
        for c in s.chars() {
            if c == '"' || c == '\\' {
                out.push('\\');
            }
            out.push(c);
        }
        out.push('"');
        out
    }
}

/// A snippet of user text for an error message (at most 60 characters).
fn shorten(s: &str) -> String {
    const MAX: usize = 60;
    if s.chars().count() <= MAX {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(MAX).collect();
        t.push('…');
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("maps/test.yaml")
    }

    const GOOD: &str = "image: map.pgm\nresolution: 0.05\norigin: [-10.5, 3.25, 0.0]\n\
                        negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

    #[test]
    fn map_saver_output_parses_with_trinary_default() {
        let y = parse(GOOD, p()).unwrap();
        assert_eq!(y.image, "map.pgm");
        assert_eq!(y.resolution_m, 0.05);
        assert_eq!(y.origin, [-10.5, 3.25, 0.0]);
        assert!(!y.negate);
        assert_eq!((y.occupied_thresh, y.free_thresh), (0.65, 0.196));
        assert_eq!(y.mode, MapMode::Trinary);
    }

    #[test]
    fn comments_quotes_crlf_and_unknown_keys_are_handled() {
        let text = "# a map\r\n---\r\nimage: \"my maps/a#1.pgm\"  # the picture\r\n\
                    resolution: 0.1 # m\r\norigin: [ 1 , -2,3 ]\r\nnegate: false\r\n\
                    occupied_thresh: 0.7\r\nfree_thresh: 0.2\r\nmode: scale\r\n\
                    extra: {a: 1}\r\nnested:\r\n  deeper: [1, 2]\r\n  - item\r\n";
        let y = parse(text, p()).unwrap();
        assert_eq!(y.image, "my maps/a#1.pgm");
        assert_eq!(y.resolution_m, 0.1);
        assert_eq!(y.origin, [1.0, -2.0, 3.0]);
        assert_eq!(y.mode, MapMode::Scale);
        let single = GOOD.replace("image: map.pgm", "image: 'it''s.png'");
        assert_eq!(parse(&single, p()).unwrap().image, "it's.png");
    }

    #[test]
    fn missing_required_key_names_key_and_file() {
        let text = GOOD.replace("resolution: 0.05\n", "");
        let msg = parse(&text, p()).unwrap_err().to_string();
        assert!(
            msg.contains("'resolution'") && msg.contains("maps/test.yaml"),
            "{msg}"
        );
        let text = GOOD.replace("free_thresh: 0.196\n", "");
        let err = parse(&text, p()).unwrap_err();
        assert!(
            matches!(
                err,
                ExportError::MissingKey {
                    key: "free_thresh",
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn non_numeric_resolution_is_rejected_with_line_number() {
        let text = GOOD.replace("0.05", "fine");
        let msg = parse(&text, p()).unwrap_err().to_string();
        assert!(
            msg.contains("line 2") && msg.contains("resolution") && msg.contains("fine"),
            "{msg}"
        );
        for bad in ["inf", "NaN", ".inf", ""] {
            let text = GOOD.replace("0.05", bad);
            assert!(parse(&text, p()).is_err(), "{bad}");
        }
    }

    #[test]
    fn non_positive_resolution_is_rejected() {
        for bad in ["0", "-0.05"] {
            let text = GOOD.replace("0.05", bad);
            let msg = parse(&text, p()).unwrap_err().to_string();
            assert!(
                msg.contains("resolution") && msg.contains("positive"),
                "{msg}"
            );
        }
    }

    #[test]
    fn thresholds_out_of_range_or_out_of_order_are_rejected() {
        for (occ, free) in [
            ("1.5", "0.196"),
            ("0.65", "-0.1"),
            ("0.3", "0.5"),
            ("0.4", "0.4"),
        ] {
            let text = GOOD
                .replace("occupied_thresh: 0.65", &format!("occupied_thresh: {occ}"))
                .replace("free_thresh: 0.196", &format!("free_thresh: {free}"));
            let msg = parse(&text, p()).unwrap_err().to_string();
            assert!(msg.contains("thresh"), "{occ} {free}: {msg}");
        }
    }

    #[test]
    fn malformed_origin_is_rejected_with_line_number() {
        for bad in ["1, 2, 3", "[1, 2]", "[1, 2, 3, 4]", "[1, x, 3]", "[1, 2, 3"] {
            let text = GOOD.replace("[-10.5, 3.25, 0.0]", bad);
            let msg = parse(&text, p()).unwrap_err().to_string();
            assert!(
                msg.contains("line 3") && msg.contains("origin"),
                "{bad}: {msg}"
            );
        }
        let block = GOOD.replace("[-10.5, 3.25, 0.0]", "\n  - 1\n  - 2\n  - 3");
        let msg = parse(&block, p()).unwrap_err().to_string();
        assert!(msg.contains("multi-line"), "{msg}");
    }

    #[test]
    fn garbage_is_rejected_with_line_number() {
        let msg = parse("P5\n10 10\n255\n", p()).unwrap_err().to_string();
        assert!(
            msg.contains("line 1") && msg.contains("key: value"),
            "{msg}"
        );
        let msg = parse("- a\n- b\n", p()).unwrap_err().to_string();
        assert!(msg.contains("line 1"), "{msg}");
        assert!(parse("", p()).is_err());
    }

    #[test]
    fn duplicate_key_is_rejected() {
        let text = format!("{GOOD}resolution: 0.1\n");
        let msg = parse(&text, p()).unwrap_err().to_string();
        assert!(msg.contains("twice") && msg.contains("line 2"), "{msg}");
    }

    #[test]
    fn bad_mode_and_negate_are_rejected() {
        let msg = parse(&format!("{GOOD}mode: fancy\n"), p())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("trinary, scale or raw"), "{msg}");
        let msg = parse(&GOOD.replace("negate: 0", "negate: 2"), p())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("negate"), "{msg}");
    }

    #[test]
    fn render_then_parse_round_trips_awkward_values() {
        let y = MapYaml {
            image: "dir with space/m\"a\\p.pgm".to_string(),
            resolution_m: 0.1 + 0.2,
            origin: [-1.0 / 3.0, 1e-7, -0.0],
            negate: true,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode: MapMode::Raw,
        };
        let text = render(&y);
        assert!(
            text.contains("origin: [-0.3333333333333333, 0.0000001, 0]"),
            "{text}"
        );
        assert_eq!(parse(&text, p()).unwrap(), y);
    }
}
