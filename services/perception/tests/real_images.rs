//! The three upstream regression photographs: same tags as the reference detections, every
//! corner within 0.1 px.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_perception::image::open;
use apprentice_perception::{Detector, DetectorConfig};
use std::path::PathBuf;

const IMAGES: [(&str, usize); 3] = [
    ("33369213973_9d9bb4cc96_c", 12),
    ("34085369442_304b6bafd9_c", 25),
    ("34139872896_defdb2f8d9_c", 10),
];

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// Parse `id, (x y), (x y), (x y), (x y)` lines.
fn reference(name: &str) -> Vec<(u32, [[f64; 2]; 4])> {
    let text = std::fs::read_to_string(data(&format!("{name}.txt"))).unwrap();
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            let (id, rest) = line.split_once(',').unwrap();
            let nums: Vec<f64> = rest
                .replace(['(', ')', ','], " ")
                .split_whitespace()
                .map(|t| t.parse().unwrap())
                .collect();
            assert_eq!(nums.len(), 8, "{line}");
            let mut c = [[0.0; 2]; 4];
            for i in 0..4 {
                c[i] = [nums[2 * i], nums[2 * i + 1]];
            }
            (id.trim().parse().unwrap(), c)
        })
        .collect()
}

fn reference_config() -> DetectorConfig {
    DetectorConfig {
        decimate: 1.0,
        refine_edges: false,
        ..DetectorConfig::default()
    }
}

#[test]
fn regression_images_match_reference_detections() {
    let mut det = Detector::new(reference_config()).unwrap();
    for (name, count) in IMAGES {
        let img = open(data(&format!("{name}.pgm"))).unwrap();
        assert_eq!((img.width(), img.height()), (799, 533));
        let expected = reference(name);
        assert_eq!(expected.len(), count, "{name}: reference file");
        let found = det.detect(&img).unwrap();
        assert_eq!(found.len(), count, "{name}: tag count");
        let mut worst: f64 = 0.0;
        // Match every reference tag to the detection with the nearest corners (same id, same
        // corner order), one-to-one.
        let mut used = vec![false; found.len()];
        for (id, corners) in &expected {
            let dist = |d: &apprentice_perception::Detection| {
                (0..4)
                    .map(|i| {
                        let dx = d.corners[i].x - corners[i][0];
                        let dy = d.corners[i].y - corners[i][1];
                        (dx * dx + dy * dy).sqrt()
                    })
                    .fold(0.0, f64::max)
            };
            let (best, err) = found
                .iter()
                .enumerate()
                .filter(|(i, d)| !used[*i] && d.id == *id)
                .map(|(i, d)| (i, dist(d)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            used[best] = true;
            assert!(err < 0.1, "{name}: tag {id} corner error {err} px");
            worst = worst.max(err);
        }
        println!("{name}: {count} tags, worst corner difference {worst:.2e} px");
    }
}

#[test]
fn jpeg_decodes_to_nearly_the_reference_grey() {
    // zune-jpeg's Y plane vs. the upstream decoder's: same size, almost all pixels within 1.
    for (name, _) in IMAGES {
        let jpg = open(data(&format!("{name}.jpg"))).unwrap();
        let pgm = open(data(&format!("{name}.pgm"))).unwrap();
        assert_eq!((jpg.width(), jpg.height()), (pgm.width(), pgm.height()));
        let far = jpg
            .as_bytes()
            .iter()
            .zip(pgm.as_bytes())
            .filter(|(a, b)| a.abs_diff(**b) > 1)
            .count();
        let differ = jpg
            .as_bytes()
            .iter()
            .zip(pgm.as_bytes())
            .filter(|(a, b)| a != b)
            .count();
        println!("{name}: {differ} pixels differ, {far} by more than 1");
        assert!(
            far * 1000 < pgm.as_bytes().len(),
            "{name}: {far} pixels off by > 1"
        );
    }
}

#[test]
fn json_output_shape() {
    use apprentice_perception::{detections_json, estimate_tag_pose, Intrinsics};
    let img = open(data("34139872896_defdb2f8d9_c.pgm")).unwrap();
    let mut det = Detector::new(reference_config()).unwrap();
    let k = Intrinsics::new(700.0, 700.0, 399.5, 266.5).unwrap();
    let list: Vec<_> = det
        .detect(&img)
        .unwrap()
        .into_iter()
        .map(|d| {
            let p = estimate_tag_pose(&d, &k, 0.1).ok();
            (d, p)
        })
        .collect();
    let v = detections_json(&list);
    let dets = v["detections"].as_array().unwrap();
    assert_eq!(dets.len(), 10);
    for d in dets {
        assert_eq!(d["id"], 0);
        let corners = d["corners"].as_array().unwrap();
        assert_eq!(corners.len(), 4);
        assert!(corners.iter().all(|c| c.as_array().unwrap().len() == 2));
        assert!(d["margin"].as_f64().unwrap() > 0.0);
        let r = d["pose"]["R"].as_array().unwrap();
        assert_eq!(r.len(), 3);
        let t = d["pose"]["t"].as_array().unwrap();
        // In front of the camera, metres.
        assert!(t[2].as_f64().unwrap() > 0.5 && t[2].as_f64().unwrap() < 5.0);
        assert!(d["error"].as_f64().unwrap() < 1e-3);
    }
}
