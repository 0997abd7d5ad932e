//! The report of a tiny evaluation run opens in a real browser: headless Chromium
//! loads `index.html` from disk, every `<img>` decodes (the page's load script
//! records it on `<body>`, read back with `--dump-dom`), and the console shows no
//! error. Skipped with a message when Chromium is not installed (CI installs it).

use glam::Vec3;
use rayvis::accel::brute::BruteForce;
use rayvis::accel::{Backend, Tracer};
use rayvis::eval::evaluate::evaluate;
use rayvis::eval::fixtures::{analytic_sphere_scene, normalised_sphere_radius};
use rayvis::eval::image::Rgb8Image;
use rayvis::eval::settings::{Backends, EvalSettings, GeometricBackend, ModelInfo};
use rayvis::visibility::neural::classifiers::SphereOracle;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn chromium() -> Option<PathBuf> {
    [
        "/usr/bin/chromium",
        "/usr/bin/chromium-browser",
        "/usr/bin/google-chrome",
    ]
    .iter()
    .map(PathBuf::from)
    .find(|p| p.is_file())
}

fn tiny_report(dir: &Path) -> serde_json::Value {
    let scene = analytic_sphere_scene(64, 48);
    let brute: Arc<dyn Tracer> = Arc::new(BruteForce::new(&scene.geometry));
    // A slightly wrong "network" so that every figure has something to show.
    let classifier = Arc::new(SphereOracle {
        center: Vec3::new(0.05, 0.0, 0.0),
        radius: 0.9 * normalised_sphere_radius(),
        sharpness: 8.0,
    });
    let run_dir = dir.join("run");
    std::fs::create_dir_all(&run_dir).unwrap();
    Rgb8Image::filled(40, 30, [10, 120, 200])
        .write_png(&run_dir.join("curves.png"))
        .unwrap();
    let model = ModelInfo {
        classifier,
        path: run_dir.join("best.safetensors"),
        metadata: vec![("kind".into(), "analytic oracle <test>".into())],
        run_dir: Some(run_dir),
        training: Default::default(),
        exact_calibration: None,
    };
    let out = dir.join("report");
    std::fs::create_dir_all(&out).unwrap();
    let mut settings = EvalSettings::tiny();
    settings.command_line = "cargo test --test report_browser".into();
    evaluate(
        &scene,
        &model,
        &Backends {
            truth: GeometricBackend {
                kind: Backend::Brute,
                tracer: brute.clone(),
            },
            others: vec![GeometricBackend {
                kind: Backend::Brute,
                tracer: brute,
            }],
        },
        &settings,
        &out,
        &|_| {},
    )
    .unwrap()
    .to_json()
}

fn attribute(dom: &str, name: &str) -> Option<String> {
    let key = format!("{name}=\"");
    let start = dom.find(&key)? + key.len();
    let end = dom[start..].find('"')? + start;
    Some(dom[start..end].to_string())
}

#[test]
fn tiny_report_has_every_json_field_and_its_images_exist() {
    let dir = tempfile::tempdir().unwrap();
    let summary = tiny_report(dir.path());
    for key in [
        "iou_by_distance",
        "silhouette_accuracy",
        "other_accuracy",
        "false_negative_rate",
        "false_positive_rate",
        "flip_soft",
        "mse",
        "confusion",
        "query_ns",
        "report",
        "mask_false_negative_rate",
        "mask_false_positive_rate",
        "network_query_ns",
        "band_accuracy",
        "flip_shadow",
        "preset",
    ] {
        assert!(summary.get(key).is_some(), "missing {key}");
    }
    assert!(summary["query_ns"]["neural"].as_f64().unwrap() > 0.0);
    assert!(summary["query_ns"]["hybrid"].as_f64().unwrap() > 0.0);
    let html = std::fs::read_to_string(dir.path().join("report/index.html")).unwrap();
    assert!(html.contains("model_curves.png"));
    assert!(html.contains("analytic oracle &lt;test&gt;"));
    let mut images = 0;
    for piece in html.split("<img src=\"").skip(1) {
        let name = &piece[..piece.find('"').unwrap()];
        image::open(dir.path().join("report").join(name)).unwrap();
        images += 1;
    }
    assert!(images >= 8, "{images} images");
}

#[test]
fn report_opens_in_headless_chromium_with_every_image_decoded_and_no_console_error() {
    let Some(browser) = chromium() else {
        eprintln!("SKIPPED: chromium is not installed (apt-get install chromium); CI installs it");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    tiny_report(dir.path());
    let page = dir.path().join("report/index.html");
    let profile = tempfile::tempdir().unwrap();
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=10000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("file://{}", page.display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start chromium");
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(90) {
            let _ = child.kill();
            panic!("chromium did not finish within 90 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let output = child.wait_with_output().unwrap();
    let dom = String::from_utf8_lossy(&output.stdout);
    let log = String::from_utf8_lossy(&output.stderr);
    let total: usize = attribute(&dom, "data-images-total")
        .unwrap_or_else(|| panic!("the load script did not run; DOM:\n{dom}\nlog:\n{log}"))
        .parse()
        .unwrap();
    let decoded: usize = attribute(&dom, "data-images-decoded")
        .unwrap()
        .parse()
        .unwrap();
    assert!(total >= 8, "{total} images");
    assert_eq!(
        decoded,
        total,
        "failed: {:?}",
        attribute(&dom, "data-images-failed")
    );
    for line in log.lines() {
        assert!(
            !(line.contains("CONSOLE")
                || line.contains("Uncaught")
                || line.contains("Failed to load resource")),
            "console message: {line}"
        );
    }
}
