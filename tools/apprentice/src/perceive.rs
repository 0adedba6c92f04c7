//! `apprentice perceive IMAGE --camera fx,fy,cx,cy --tag-size M [--family F] [--decimate N] [--json]`:
//! detect AprilTags in one PGM/PNG/JPEG file and print each tag's corners and pose.

use anyhow::Context;
use apprentice_perception::{
    detections_json, estimate_tag_pose, Detector, DetectorConfig, Family, Intrinsics,
};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Image file: PGM/PPM (binary), PNG or JPEG; colour is reduced to grey.
    image: PathBuf,
    /// Pinhole intrinsics in pixels: fx,fy,cx,cy.
    #[arg(long, value_name = "FX,FY,CX,CY", value_parser = parse_camera)]
    camera: Intrinsics,
    /// Tag size in metres (edge of the black square).
    #[arg(long, value_name = "METRES")]
    tag_size: f64,
    /// Tag family (tag36h11, tag25h9, tag16h5, tagCircle21h7, tagCircle49h12, tagCustom48h12,
    /// tagStandard41h12, tagStandard52h13).
    #[arg(long, default_value = "tag36h11")]
    family: Family,
    /// Quad decimation factor (1 = full resolution; corners are refined on the full image).
    #[arg(long, default_value_t = 2.0)]
    decimate: f32,
    /// Gaussian blur sigma before quad detection (negative sharpens).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    sigma: f32,
    /// Detector threads.
    #[arg(long, default_value_t = 1)]
    threads: u32,
    /// Refuse an image whose header declares more decoded bytes than this (width x height x bytes
    /// per pixel), before decoding it. Default 48 MiB: a 4096x2160 frame at 4 bytes a pixel.
    #[arg(long, value_name = "BYTES", default_value_t = apprentice_perception::image::DEFAULT_MAX_IMAGE_BYTES)]
    max_image_bytes: usize,
    /// Print JSON: {"detections": [{"id", "corners", "margin", "pose": {"t", "R"}, "error"}]}.
    #[arg(long)]
    json: bool,
}

fn parse_camera(s: &str) -> Result<Intrinsics, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>().map_err(|e| format!("{t:?}: {e}")))
        .collect::<Result<_, _>>()?;
    let [fx, fy, cx, cy] = v[..] else {
        return Err(format!(
            "expected 4 comma-separated numbers, got {}",
            v.len()
        ));
    };
    Intrinsics::new(fx, fy, cx, cy).map_err(|e| e.to_string())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let image = apprentice_perception::image::open_limited(&args.image, args.max_image_bytes)
        .with_context(|| format!("reading {}", args.image.display()))?;
    let mut detector = Detector::new(DetectorConfig {
        families: vec![args.family],
        decimate: args.decimate,
        sigma: args.sigma,
        threads: args.threads,
        ..DetectorConfig::default()
    })?;
    let detections = detector.detect(&image)?;
    let with_poses: Vec<_> = detections
        .into_iter()
        .map(|d| {
            let pose = estimate_tag_pose(&d, &args.camera, args.tag_size);
            (d, pose)
        })
        .collect();
    if let Some((_, Err(e))) = with_poses.iter().find(|(_, p)| p.is_err()) {
        log::warn!("pose estimation failed: {e}");
    }
    let with_poses: Vec<_> = with_poses.into_iter().map(|(d, p)| (d, p.ok())).collect();
    if args.json {
        println!("{}", detections_json(&with_poses));
        return Ok(());
    }
    println!(
        "{}: {}x{}, {} tag(s)",
        args.image.display(),
        image.width(),
        image.height(),
        with_poses.len()
    );
    for (d, pose) in &with_poses {
        let corners: Vec<String> = d
            .corners
            .iter()
            .map(|p| format!("({:.2}, {:.2})", p.x, p.y))
            .collect();
        print!(
            "{} {:>4}  margin {:6.1}  corners {}",
            d.family,
            d.id,
            d.margin,
            corners.join(" ")
        );
        match pose {
            Some(p) => println!(
                "  t = [{:.4}, {:.4}, {:.4}] m  err {:.2e}  reproj {:.3} px",
                p.translation.x, p.translation.y, p.translation.z, p.error, p.reprojection_px
            ),
            None => println!("  (no pose)"),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_argument() {
        let k = parse_camera("900,901.5, 640,360").unwrap();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (900.0, 901.5, 640.0, 360.0));
        assert!(parse_camera("900,900,640").is_err());
        assert!(parse_camera("0,900,640,360").is_err());
        assert!(parse_camera("a,900,640,360").is_err());
    }
}
