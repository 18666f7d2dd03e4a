//! OpenCV calibration files read into `Intrinsics`: FileStorage YAML (`%YAML:1.0` with
//! `!!opencv-matrix` entries, parsed as the subset OpenCV writes) and the JSON form
//! `{"camera_matrix": [[..], [..], [..]], "dist_coeffs": [..], "image_width", "image_height"}`.

use std::collections::HashMap;

use crate::camera::{Distortion, Intrinsics};

/// Why an OpenCV calibration file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationFileError {
    #[error("not an OpenCV calibration file: expected `%YAML:1.0` or a JSON object")]
    UnknownFormat,
    #[error("line {line}: {message}")]
    Yaml { line: usize, message: String },
    #[error("invalid JSON: {message}")]
    Json { message: String },
    #[error("missing key `{key}`")]
    MissingKey { key: &'static str },
    #[error("`{key}`: {message}")]
    Value { key: &'static str, message: String },
}

/// The keys read, each with the names the two forms use.
const WIDTH: &str = "image_width";
const HEIGHT: &str = "image_height";
const CAMERA_MATRIX: &str = "camera_matrix";
const YAML_DISTORTION: [&str; 2] = ["distortion_coefficients", "dist_coeffs"];
const JSON_DISTORTION: [&str; 2] = ["dist_coeffs", "distortion_coefficients"];

/// Relative size of a skew or off-model entry still taken as zero.
const ZERO_TOLERANCE: f64 = 1e-9;

/// The numbers behind each top-level key: a scalar is one number, a matrix its data row-major.
type Fields = HashMap<String, Vec<f64>>;

/// Parse an OpenCV calibration file, YAML or JSON (told apart by the first character).
pub fn parse_opencv_calibration(text: &str) -> Result<Intrinsics, CalibrationFileError> {
    let trimmed = text.trim_start_matches('\u{feff}').trim_start();
    let (fields, distortion_keys) = if trimmed.starts_with("%YAML") {
        (yaml_fields(text)?, YAML_DISTORTION)
    } else if trimmed.starts_with('{') {
        (json_fields(trimmed)?, JSON_DISTORTION)
    } else {
        return Err(CalibrationFileError::UnknownFormat);
    };
    intrinsics_from(&fields, distortion_keys)
}

fn intrinsics_from(
    fields: &Fields,
    distortion_keys: [&'static str; 2],
) -> Result<Intrinsics, CalibrationFileError> {
    let get = |key: &'static str| {
        fields
            .get(key)
            .ok_or(CalibrationFileError::MissingKey { key })
    };
    let size = |key: &'static str| -> Result<u32, CalibrationFileError> {
        match get(key)?.as_slice() {
            [v] if *v >= 1.0 && v.fract() == 0.0 && *v <= f64::from(u32::MAX) => Ok(*v as u32),
            other => Err(value(
                key,
                format!("expected a positive whole number, got {other:?}"),
            )),
        }
    };
    let (width, height) = (size(WIDTH)?, size(HEIGHT)?);
    let k = get(CAMERA_MATRIX)?;
    let [fx, skew, cx, k10, fy, cy, k20, k21, k22] = k.as_slice() else {
        return Err(value(
            CAMERA_MATRIX,
            format!("expected 3×3 = 9 numbers, got {}", k.len()),
        ));
    };
    if !(*fx > 0.0 && *fy > 0.0) {
        return Err(value(
            CAMERA_MATRIX,
            format!("focal lengths must be positive, got fx {fx}, fy {fy}"),
        ));
    }
    let negligible = |v: f64| v.abs() <= ZERO_TOLERANCE * fx.max(*fy);
    if !negligible(*skew) {
        return Err(value(
            CAMERA_MATRIX,
            format!("skew {skew} is not supported: the camera model has square-grid pixels"),
        ));
    }
    if !(negligible(*k10) && negligible(*k20) && negligible(*k21) && (k22 - 1.0).abs() < 1e-9) {
        return Err(value(
            CAMERA_MATRIX,
            "expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]".to_string(),
        ));
    }
    let (key, d) = distortion_keys
        .iter()
        .find_map(|&key| fields.get(key).map(|d| (key, d)))
        .ok_or(CalibrationFileError::MissingKey {
            key: distortion_keys[0],
        })?;
    if !matches!(d.len(), 4 | 5 | 8 | 12 | 14) {
        return Err(value(
            key,
            format!("expected 4, 5, 8, 12 or 14 coefficients, got {}", d.len()),
        ));
    }
    if let Some(extra) = d.iter().skip(5).find(|c| **c != 0.0) {
        return Err(value(
            key,
            format!(
                "coefficient {extra} beyond k3 is not supported: recalibrate without the \
                 rational, thin-prism or tilt models"
            ),
        ));
    }
    Ok(Intrinsics {
        width,
        height,
        fx: *fx,
        fy: *fy,
        cx: *cx,
        cy: *cy,
        distortion: Distortion {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d.get(4).copied().unwrap_or(0.0),
        },
    })
}

fn value(key: &'static str, message: String) -> CalibrationFileError {
    CalibrationFileError::Value { key, message }
}

/// Top-level keys of OpenCV's FileStorage YAML: scalars, flow sequences, and nested mappings
/// (`!!opencv-matrix`) whose `data` is kept after checking `rows`·`cols`.
fn yaml_fields(text: &str) -> Result<Fields, CalibrationFileError> {
    let mut fields = Fields::new();
    let mut open: Option<(String, usize, HashMap<String, Vec<f64>>)> = None;
    let mut lines = text.lines().enumerate().peekable();
    let close = |open: Option<(String, usize, HashMap<String, Vec<f64>>)>,
                 fields: &mut Fields|
     -> Result<(), CalibrationFileError> {
        let Some((key, line, mut mapping)) = open else {
            return Ok(());
        };
        let Some(data) = mapping.remove("data") else {
            // A nested mapping that is not a matrix carries nothing we read.
            return Ok(());
        };
        let dimension = |name: &str| mapping.get(name).and_then(|v| v.first().copied());
        if let (Some(rows), Some(cols)) = (dimension("rows"), dimension("cols"))
            && (rows * cols) as usize != data.len()
        {
            return Err(CalibrationFileError::Yaml {
                line,
                message: format!("`{key}` is {rows}×{cols} but has {} numbers", data.len()),
            });
        }
        fields.insert(key, data);
        Ok(())
    };
    while let Some((index, raw)) = lines.next() {
        let line = index + 1;
        let content = raw.trim_end();
        let trimmed = content.trim_start();
        if trimmed.is_empty()
            || trimmed.starts_with('#')
            || trimmed.starts_with('%')
            || trimmed == "---"
            || trimmed == "..."
        {
            continue;
        }
        let indented = content.len() != trimmed.len();
        let Some((key, rest)) = trimmed.split_once(':') else {
            return Err(CalibrationFileError::Yaml {
                line,
                message: format!("expected `key: value`, got {trimmed:?}"),
            });
        };
        let mut rest = rest.trim().to_string();
        if rest.starts_with('[') {
            while !rest.contains(']') {
                let Some((_, more)) = lines.next() else {
                    return Err(CalibrationFileError::Yaml {
                        line,
                        message: format!("`{key}`: unclosed `[`"),
                    });
                };
                rest.push(' ');
                rest.push_str(more.trim());
            }
        }
        let key = key.trim().to_string();
        if indented {
            let Some((_, _, mapping)) = open.as_mut() else {
                return Err(CalibrationFileError::Yaml {
                    line,
                    message: format!("indented `{key}` outside a mapping"),
                });
            };
            if let Some(numbers) = yaml_numbers(&rest) {
                mapping.insert(key, numbers);
            }
            continue;
        }
        close(open.take(), &mut fields)?;
        if rest.is_empty() || rest.starts_with("!!") {
            open = Some((key, line, HashMap::new()));
        } else if let Some(numbers) = yaml_numbers(&rest) {
            fields.insert(key, numbers);
        }
    }
    close(open, &mut fields)?;
    Ok(fields)
}

/// The numbers of a scalar or a flow sequence; None for text (dates, names, `dt: d`).
fn yaml_numbers(value: &str) -> Option<Vec<f64>> {
    let inner = value
        .strip_prefix('[')
        .and_then(|v| v.strip_suffix(']'))
        .unwrap_or(value);
    inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().ok())
        .collect()
}

/// Top-level keys of the JSON form; nested lists are flattened row-major.
fn json_fields(text: &str) -> Result<Fields, CalibrationFileError> {
    let document: serde_json::Value =
        serde_json::from_str(text).map_err(|e| CalibrationFileError::Json {
            message: e.to_string(),
        })?;
    let object = document.as_object().ok_or(CalibrationFileError::Json {
        message: "expected an object at the top level".to_string(),
    })?;
    fn flatten(value: &serde_json::Value, out: &mut Vec<f64>) -> bool {
        match value {
            serde_json::Value::Number(n) => n.as_f64().map(|v| out.push(v)).is_some(),
            serde_json::Value::Array(items) => items.iter().all(|item| flatten(item, out)),
            _ => false,
        }
    }
    Ok(object
        .iter()
        .filter_map(|(key, value)| {
            let mut numbers = Vec::new();
            flatten(value, &mut numbers).then(|| (key.clone(), numbers))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "%YAML:1.0
---
calibration_time: \"Mon 03 Mar 2025 10:00:00 CET\"
image_width: 1000
image_height: 660
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.1002e+03, 0., 5.0310e+02, 0., 1.0981e+03,
       3.2750e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -1.2e-01, 5.0e-02, 1.0e-03, -1.5e-03, 0. ]
avg_reprojection_error: 4.2e-02
";

    fn expected() -> Intrinsics {
        Intrinsics {
            width: 1000,
            height: 660,
            fx: 1100.2,
            fy: 1098.1,
            cx: 503.1,
            cy: 327.5,
            distortion: Distortion {
                k1: -0.12,
                k2: 0.05,
                p1: 0.001,
                p2: -0.0015,
                k3: 0.0,
            },
        }
    }

    fn check(text: &str, want: Result<Intrinsics, CalibrationFileError>) {
        assert_eq!(parse_opencv_calibration(text), want, "{text}");
    }

    #[test]
    fn reads_opencv_yaml() {
        check(YAML, Ok(expected()));
        check(&YAML.replace("%YAML:1.0", "%YAML 1.0"), Ok(expected()));
    }

    #[test]
    fn reads_json_nested_and_flat() {
        check(
            r#"{"camera_matrix": [[1100.2, 0, 503.1], [0, 1098.1, 327.5], [0, 0, 1]],
                "dist_coeffs": [[-0.12, 0.05, 0.001, -0.0015, 0.0]],
                "image_width": 1000, "image_height": 660}"#,
            Ok(expected()),
        );
        check(
            r#"{"camera_matrix": [1100.2, 0, 503.1, 0, 1098.1, 327.5, 0, 0, 1],
                "distortion_coefficients": [-0.12, 0.05, 0.001, -0.0015],
                "image_width": 1000, "image_height": 660, "note": "bench"}"#,
            Ok(expected()),
        );
    }

    #[test]
    fn errors_name_the_key() {
        check(
            &YAML.replace("image_height: 660\n", ""),
            Err(CalibrationFileError::MissingKey { key: HEIGHT }),
        );
        check(
            &YAML.replace("distortion_coefficients", "other"),
            Err(CalibrationFileError::MissingKey {
                key: "distortion_coefficients",
            }),
        );
        check(
            r#"{"camera_matrix": [1, 0, 2, 0, 1, 3, 0, 0, 1], "image_width": 4, "image_height": 3}"#,
            Err(CalibrationFileError::MissingKey { key: "dist_coeffs" }),
        );
        let Err(CalibrationFileError::Value { key, message }) =
            parse_opencv_calibration(&YAML.replace("1.1002e+03, 0.,", "1.1002e+03, 2.,"))
        else {
            panic!("skew accepted")
        };
        assert_eq!(key, CAMERA_MATRIX);
        assert!(message.contains("skew 2"), "{message}");
        let rational = YAML
            .replace("cols: 5", "cols: 8")
            .replace("-1.5e-03, 0. ]", "-1.5e-03, 0., 0.3, 0., 0. ]");
        assert!(matches!(
            parse_opencv_calibration(&rational),
            Err(CalibrationFileError::Value {
                key: "distortion_coefficients",
                ..
            })
        ));
        assert!(matches!(
            parse_opencv_calibration(&YAML.replace("rows: 3", "rows: 4")),
            Err(CalibrationFileError::Yaml { line: 7, .. })
        ));
        check("width = 3", Err(CalibrationFileError::UnknownFormat));
    }
}
