//! `apprentice robot collision-setup` (the allowed-collision list, sampled, written into the
//! robot TOML) and `apprentice robot show --collision` (the collision geometry drawn as a PNG).
use std::path::Path;

use anyhow::Context;
use apprentice_robot::collision::{
    allowed_by_sampling, parry, to_parry, write_setup_block, AllowedReason,
};
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::{FrameId, Robot};
use parry::glamx::DVec3;
use parry::query::Ray;

/// Samples the configuration space, prints the allowed pairs by reason, and rewrites the
/// generated block of the robot's TOML (unless `dry_run`).
pub fn setup(robot: &Robot, samples: usize, seed: u64, dry_run: bool) -> anyhow::Result<()> {
    let report = allowed_by_sampling(
        &robot.model,
        &robot.collision,
        &robot.nominal,
        samples,
        seed,
    );
    let count = |r: AllowedReason| report.allowed.iter().filter(|p| p.reason == r).count();
    println!(
        "{}: {} links with geometry, {} pairs, {} samples (seed {seed})",
        robot.name,
        robot.collision.links().len(),
        report.pairs,
        samples
    );
    println!(
        "not checked: {} adjacent, {} always in contact, {} in contact at the nominal posture, {} never in contact, {} user; checked: {}",
        count(AllowedReason::Adjacent),
        count(AllowedReason::Always),
        count(AllowedReason::Default),
        count(AllowedReason::Never),
        count(AllowedReason::User),
        report.pairs - report.allowed.len()
    );
    if !report.found_by_search.is_empty() {
        println!(
            "{} pairs in contact in none of the samples were brought into contact by the search and stay checked",
            report.found_by_search.len()
        );
    }
    if dry_run {
        for (a, b) in &report.found_by_search {
            println!("  {a} / {b}: checked (found by the contact search)");
        }
        for p in &report.allowed {
            println!("  {} / {}: {}", p.a, p.b, p.reason.as_str());
        }
        return Ok(());
    }
    let path = &robot.config_path;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let out = write_setup_block(&text, &report)
        .with_context(|| format!("updating {}", path.display()))?;
    // Check the result loads before replacing the file: nothing is lost on a bad write.
    let tmp = path.with_extension("toml.collision-setup");
    std::fs::write(&tmp, &out).with_context(|| format!("writing {}", tmp.display()))?;
    let check = Robot::from_config_file(&tmp).map(|_| ());
    if let Err(e) = check {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).context("the rewritten config does not load; the file is unchanged");
    }
    std::fs::rename(&tmp, path).with_context(|| format!("replacing {}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}

const VIEW: usize = 360;

/// Colour of a link: a fixed palette by link index; red when in collision.
fn colour(i: usize, hit: bool) -> [f64; 3] {
    if hit {
        return [0.9, 0.1, 0.1];
    }
    const PALETTE: [[f64; 3]; 8] = [
        [0.30, 0.55, 0.85],
        [0.40, 0.75, 0.40],
        [0.90, 0.65, 0.20],
        [0.60, 0.45, 0.80],
        [0.30, 0.75, 0.75],
        [0.80, 0.50, 0.60],
        [0.65, 0.65, 0.35],
        [0.55, 0.55, 0.60],
    ];
    PALETTE[i % PALETTE.len()]
}

/// Draws every collision shape at configuration `q` in three orthographic views (front: looking
/// along -x; side: along +y; top: along -z), shaded by the surface normal; links of a checked
/// pair in contact are red. Returns the links in contact.
pub fn draw(robot: &Robot, q: &[f64], out: &Path) -> anyhow::Result<Vec<(String, String, f64)>> {
    let model = &robot.model;
    let cm = &robot.collision;
    let mut state = model.new_state();
    model.forward_kinematics(q, &mut state)?;
    let contacts = cm.self_contacts(&state, 0.0);
    let mut red = vec![false; model.frame_count()];
    for (a, b, _) in &contacts {
        red[a.index()] = true;
        red[b.index()] = true;
    }
    // Shapes in the base frame.
    let mut placed = Vec::new();
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for s in cm.shapes() {
        let pose = s.parry_pose(&state.pose(s.frame)?);
        let r = s.primitive.bounding_radius();
        lo = lo.inf(&(pose.translation - Vector3::repeat(r)));
        hi = hi.sup(&(pose.translation + Vector3::repeat(r)));
        placed.push((s, pose, r));
    }
    anyhow::ensure!(
        !placed.is_empty(),
        "robot `{}` has no collision geometry",
        robot.name
    );
    let centre = (lo + hi) / 2.0;
    let half = ((hi - lo).max() / 2.0) * 1.05;
    let px = 2.0 * half / VIEW as f64;
    // (ray direction, image-right axis, image-up axis) per view.
    let views: [(Vector3<f64>, Vector3<f64>, Vector3<f64>); 3] = [
        (-Vector3::x(), -Vector3::y(), Vector3::z()),
        (Vector3::y(), Vector3::x(), Vector3::z()),
        (-Vector3::z(), -Vector3::y(), Vector3::x()),
    ];
    let light = Vector3::new(0.5, 0.3, 0.8).normalize();
    let (w, h) = (VIEW * 3, VIEW);
    let mut rgb = vec![255u8; w * h * 3];
    for (v, (dir, right, up)) in views.iter().enumerate() {
        for row in 0..VIEW {
            for col in 0..VIEW {
                let u = (col as f64 + 0.5) * px - half;
                let t = half - (row as f64 + 0.5) * px;
                let origin = centre + right * u + up * t - dir * (4.0 * half);
                let ray = Ray::new(
                    DVec3::new(origin.x, origin.y, origin.z),
                    DVec3::new(dir.x, dir.y, dir.z),
                );
                let mut best: Option<(f64, Vector3<f64>, FrameId)> = None;
                for (s, pose, r) in &placed {
                    // Skip shapes whose bounding sphere the ray misses.
                    let c = pose.translation - origin;
                    let along = c.dot(dir);
                    if (c - dir * along).norm() > *r {
                        continue;
                    }
                    if let Some(hit) =
                        s.shape()
                            .cast_ray_and_get_normal(&to_parry(pose), &ray, 10.0 * half, true)
                    {
                        if best.is_none_or(|b| hit.time_of_impact < b.0) {
                            let n = hit.normal;
                            best = Some((hit.time_of_impact, Vector3::new(n.x, n.y, n.z), s.frame));
                        }
                    }
                }
                let i = (row * w + v * VIEW + col) * 3;
                let pixel = match best {
                    Some((_, n, frame)) => {
                        let base = colour(frame.index(), red[frame.index()]);
                        let shade = 0.35 + 0.65 * n.dot(&light).abs();
                        base.map(|c| (c * shade * 255.0).round().clamp(0.0, 255.0) as u8)
                    }
                    // View separators.
                    None if col == 0 && v > 0 => [120, 120, 120],
                    None => [255, 255, 255],
                };
                rgb[i..i + 3].copy_from_slice(&pixel);
            }
        }
    }
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header()?;
    writer.write_image_data(&rgb)?;
    writer.finish()?;
    let name = |f: FrameId| model.frame(f).map_or("?", |f| f.name.as_str()).to_string();
    Ok(contacts
        .into_iter()
        .map(|(a, b, p)| (name(a), name(b), p.distance))
        .collect())
}
