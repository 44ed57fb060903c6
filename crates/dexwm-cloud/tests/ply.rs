//! PLY round trips in both encodings and refusal of malformed files.
#![allow(clippy::unwrap_used)]

use dexwm_cloud::{Cloud, CloudError, PlyEncoding, parse_ply, read_ply, write_ply};
use std::path::Path;

fn sample() -> Cloud {
    let points = (0..257).map(|i| {
        let t = i as f32 * 0.37;
        [t.sin() * 0.1, t.cos() * 1e-7, 1.0 / (1.0 + t)]
    });
    let points: Vec<_> = points.collect();
    let ids = (0..257).map(|i| i as f32).collect();
    let phase = (0..257).map(|i| (i as f32).sqrt() * std::f32::consts::PI).collect();
    Cloud { points, properties: vec![("id".into(), ids), ("phase".into(), phase)] }
}

#[test]
fn ply_round_trips_bit_exactly_in_both_encodings() {
    let dir = tempfile::tempdir().unwrap();
    for enc in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian] {
        let path = dir.path().join(format!("{enc:?}.ply"));
        let cloud = sample();
        write_ply(&path, &cloud, enc).unwrap();
        let back = read_ply(&path).unwrap();
        let bits = |c: &Cloud| c.points.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&cloud), "{enc:?}");
        assert_eq!(back.properties, cloud.properties, "{enc:?}");
        assert_eq!(back.property("phase").unwrap().len(), 257);
    }
}

#[test]
fn reads_other_types_elements_and_big_endian() {
    // double coordinates, a uchar colour, and a face element with lists after the vertices.
    let mut bytes = b"ply\nformat binary_big_endian 1.0\ncomment x\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    for (p, red) in [([1.5f64, -2.0, 0.25], 255u8), ([0.0, 1e-3, 3.0], 7)] {
        for c in p {
            bytes.extend_from_slice(&c.to_be_bytes());
        }
        bytes.push(red);
    }
    bytes.push(3);
    for i in [0i32, 1, 1] {
        bytes.extend_from_slice(&i.to_be_bytes());
    }
    let cloud = parse_ply(&bytes, Path::new("be.ply")).unwrap();
    assert_eq!(cloud.points, vec![[1.5, -2.0, 0.25], [0.0, 1e-3, 3.0]]);
    assert_eq!(cloud.property("red").unwrap(), &[255.0, 7.0]);

    let ascii = b"ply\r\nformat ascii 1.0\r\nelement vertex 2\r\nproperty float z\r\nproperty float y\r\nproperty float x\r\nend_header\r\n1 2 3\r\n4 5 6\r\n";
    let cloud = parse_ply(ascii, Path::new("crlf.ply")).unwrap();
    assert_eq!(cloud.points, vec![[3.0, 2.0, 1.0], [6.0, 5.0, 4.0]]);
}

fn ply_error(bytes: &[u8]) -> String {
    match parse_ply(bytes, Path::new("bad.ply")) {
        Err(e @ CloudError::Ply { .. }) => e.to_string(),
        other => panic!("expected a PLY error, got {other:?}"),
    }
}

#[test]
fn malformed_ply_gets_a_clear_error() {
    let head =
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let e = ply_error(format!("{head}0 0 0\n1 1 1\n").as_bytes());
    assert!(e.contains("bad.ply") && e.contains("vertex 2") && e.contains("fewer elements"), "{e}");
    let e = ply_error(format!("{head}0 0 0\n1 1 1\n2 2 2\n3 3 3\n").as_bytes());
    assert!(e.contains("counts are wrong"), "{e}");
    let e = ply_error(format!("{head}0 0 0\nnan 1 1\n2 2 2\n").as_bytes());
    assert!(e.contains("vertex 1") && e.contains("not finite"), "{e}");
    let e =
        ply_error(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n");
    assert!(e.contains("x, y, z"), "{e}");
    let e = ply_error(b"ply\nformat ascii 1.0\nelement vertex 1\n");
    assert!(e.contains("end_header"), "{e}");
    let e = ply_error(b"solid cube\n");
    assert!(e.contains("ply"), "{e}");
    let e = ply_error(b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0");
    assert!(e.contains("vertex 0") && e.contains("end of file"), "{e}");
}

#[test]
fn writer_refuses_nan_and_ragged_properties() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.ply");
    let nan = Cloud::from_points(vec![[0.0, f32::NAN, 0.0]]);
    assert!(write_ply(&path, &nan, PlyEncoding::Ascii).unwrap_err().to_string().contains("vertex 0"));
    let ragged = Cloud { points: vec![[0.0; 3]; 2], properties: vec![("id".into(), vec![1.0])] };
    assert!(write_ply(&path, &ragged, PlyEncoding::BinaryLittleEndian).unwrap_err().to_string().contains("\"id\""));
}

#[test]
fn header_counts_beyond_the_file_fail_at_the_first_missing_row_without_allocating_them() {
    let huge = b"ply\nformat ascii 1.0\nelement vertex 99999999999999999\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n";
    let e = parse_ply(huge, Path::new("huge.ply")).unwrap_err().to_string();
    assert!(e.contains("huge.ply") && e.contains("vertex 1") && e.contains("fewer elements"), "{e}");
    let binary = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0";
    let e = parse_ply(binary, Path::new("short.ply")).unwrap_err().to_string();
    assert!(e.contains("vertex 1") && e.contains("fewer elements"), "{e}");
    // An element with no properties claims nothing it must read.
    let empty = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement note 99999999999999999\nend_header\n1 2 3\n";
    assert_eq!(parse_ply(empty, Path::new("note.ply")).unwrap().points, vec![[1.0, 2.0, 3.0]]);
}
