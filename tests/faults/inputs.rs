//! Hostile inputs (issue 23): archives with duplicate header keys.

use super::bounded::{assert_input_error, rayvis_bounded};
use super::repository;
use std::path::Path;

/// A stored `.npz` of `members` (name, `.npy` header dictionary, data).
pub fn npz_with_headers(members: &[(&str, &str, &[u8])]) -> Vec<u8> {
    let mut archive = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let stored =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, dictionary, data) in members {
        let mut header = dictionary.to_string();
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(data);
        archive.start_file(*name, stored).unwrap();
        std::io::Write::write_all(&mut archive, &bytes).unwrap();
    }
    archive.finish().unwrap().into_inner()
}

/// The archive: `x.npy` names `shape` twice, the first true (2 rows of
/// 6 floats, the bytes that follow), the second 10¹² rows.
pub fn duplicate_shape_npz() -> Vec<u8> {
    npz_with_headers(&[
        (
            "x.npy",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 6), 'shape': (1000000000000, 6), }",
            &[0; 48],
        ),
        (
            "y.npy",
            "{'descr': '|u1', 'fortran_order': False, 'shape': (2,), }",
            &[0, 1],
        ),
    ])
}

/// `.npz` headers that name a key twice: an input error naming the key, where
/// the size check used to read the first `shape` and the decoder the last (an
/// abort on its size, exit 134).
#[test]
fn an_npz_header_with_a_duplicate_key_is_refused() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    std::fs::write(root.join("dup.npz"), duplicate_shape_npz()).unwrap();
    let scene = repository().join("scenes/sphere.toml");
    let arguments = [
        "train",
        scene.to_str().unwrap(),
        "--data",
        "dup.npz",
        "--val",
        "dup.npz",
        "-o",
        "run",
        "--threads",
        "1",
    ];
    let ended = rayvis_bounded(root, &arguments, 60);
    assert_input_error(&ended, &["dup.npz", "shape", "twice"], "train --data");
    let bytes = duplicate_shape_npz();
    let error =
        rayvis::train::data::read_npz_from(Path::new("dup.npz"), std::io::Cursor::new(&bytes))
            .unwrap_err();
    assert!(error.to_string().contains("twice"), "{error}");
}
