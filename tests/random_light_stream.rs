//! The random lights of the evaluation are lights nobody chose: their stream,
//! `Domain::RandomLights`, is read by `src/eval/random_lights.rs` alone (and
//! declared in `src/support/rng.rs`), never by training, a preset, the sampler
//! or a threshold. The keys themselves are checked distinct in
//! `support::rng`'s tests; this checks who reads the stream.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, found: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, found);
        } else if path.extension().is_some_and(|e| e == "rs") {
            found.push(path);
        }
    }
}

#[test]
fn only_the_random_lights_module_reads_the_random_light_stream() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    assert!(files.len() > 50, "the source tree was found");
    let mut readers: Vec<String> = files
        .iter()
        .filter(|path| {
            let text = std::fs::read_to_string(path).unwrap();
            text.contains("RandomLights")
                && text.lines().any(|line| {
                    line.contains("Domain::RandomLights") || line.contains("RandomLights =")
                })
        })
        .map(|path| {
            path.strip_prefix(root)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/")
        })
        .collect();
    readers.sort();
    assert_eq!(
        readers,
        vec!["src/eval/random_lights.rs", "src/support/rng.rs"],
        "Domain::RandomLights must stay out of training, presets and sampling"
    );
}
