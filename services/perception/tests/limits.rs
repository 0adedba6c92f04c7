//! Decoded-size limits (issue 19, finding 10): a PNG or JPEG whose header declares a huge image is
//! refused by name before a pixel buffer is allocated (before: `apprentice perceive` on a 4.2 MB
//! PNG declaring 32767x32767 peaked at 5.25 GB), and the service counts such images and goes on.
//! The hostile files are made here from small valid ones: a PNG's IHDR patched (CRC recomputed),
//! a JPEG's SOF patched.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::Lcm;
use apprentice_lcmtypes::bot_core::image_t;
use apprentice_lcmtypes::channels;
use apprentice_perception::image::{decode, decode_limited, DEFAULT_MAX_IMAGE_BYTES};
use apprentice_perception::service::{run, ImageRejected, PerceptionService};
use apprentice_perception::ImageError;
use apprentice_scene::{GrayImage, Renderer, Scene};
use apprentice_service::{ManualClock, ServiceStats, Shutdown};
use rand::SeedableRng;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// A valid `w`x`h` RGB PNG (a gradient).
fn small_png(w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().unwrap();
    let data: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
    wr.write_image_data(&data).unwrap();
    wr.finish().unwrap();
    out
}

/// `png` with the IHDR's width and height replaced and its CRC recomputed (a valid header).
fn patch_png_size(png: &[u8], w: u32, h: u32) -> Vec<u8> {
    let mut p = png.to_vec();
    assert_eq!(&p[12..16], b"IHDR");
    p[16..20].copy_from_slice(&w.to_be_bytes());
    p[20..24].copy_from_slice(&h.to_be_bytes());
    let crc = crc32fast::hash(&p[12..29]);
    p[29..33].copy_from_slice(&crc.to_be_bytes());
    p
}

/// One of the committed upstream test photos (799x533 JPEG, 3 components).
fn photo_jpeg() -> Vec<u8> {
    std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/33369213973_9d9bb4cc96_c.jpg"
    ))
    .unwrap()
}

/// Offset of the SOF segment's height field (width follows).
fn sof_offset(jpeg: &[u8]) -> usize {
    let mut i = 2;
    loop {
        assert_eq!(jpeg[i], 0xff, "marker expected at {i}");
        let marker = jpeg[i + 1];
        let len = usize::from(u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]));
        if matches!(marker, 0xc0..=0xcf) && !matches!(marker, 0xc4 | 0xc8 | 0xcc) {
            return i + 5;
        }
        i += 2 + len;
    }
}

fn patch_jpeg_size(jpeg: &[u8], w: u16, h: u16) -> Vec<u8> {
    let mut j = jpeg.to_vec();
    let at = sof_offset(&j);
    j[at..at + 2].copy_from_slice(&h.to_be_bytes());
    j[at + 2..at + 4].copy_from_slice(&w.to_be_bytes());
    j
}

#[test]
fn a_png_declaring_32767_squared_is_refused_by_name() {
    let good = small_png(64, 48);
    assert_eq!(decode(&good).unwrap().width(), 64);
    let e = decode(&patch_png_size(&good, 32767, 32767)).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("PNG image declares 32767x32767")
            && text.contains(&format!("limit of {DEFAULT_MAX_IMAGE_BYTES} bytes")),
        "{text}"
    );
    // RGB: 3 bytes a pixel.
    assert!(matches!(
        e,
        ImageError::TooLarge { width: 32767, height: 32767, bytes, .. } if bytes == 3 * 32767 * 32767
    ));
    // The limit is on the declared output: exactly at it decodes, one byte under refuses.
    assert!(decode_limited(&good, 64 * 48 * 3).is_ok());
    assert!(matches!(
        decode_limited(&good, 64 * 48 * 3 - 1),
        Err(ImageError::TooLarge {
            width: 64,
            height: 48,
            bytes: 9216,
            limit: 9215,
            ..
        })
    ));
    // The default is 48 MiB: an RGB header of 4096x4096 (exactly 48 MiB) passes the check (and
    // fails later for its missing pixels), 4096x4097 is refused.
    let at_limit = decode(&patch_png_size(&good, 4096, 4096)).unwrap_err();
    assert!(matches!(at_limit, ImageError::Png { .. }), "{at_limit}");
    assert!(matches!(
        decode(&patch_png_size(&good, 4096, 4097)),
        Err(ImageError::TooLarge {
            bytes: 50_343_936,
            limit: 50_331_648,
            ..
        })
    ));
}

#[test]
fn a_jpeg_declaring_16384_squared_is_refused_by_name() {
    let good = photo_jpeg();
    let img = decode(&good).unwrap();
    assert_eq!((img.width(), img.height()), (799, 533));
    // 16384 is the largest side zune-jpeg takes by default: 805 MB of planes.
    for side in [16384u16, 32767, 65535] {
        let text = decode(&patch_jpeg_size(&good, side, side))
            .unwrap_err()
            .to_string();
        assert!(
            text.contains(&format!("JPEG image declares {side}x{side}")),
            "{side}: {text}"
        );
    }
    // Three components: 799 x 533 x 3 bytes.
    assert!(decode_limited(&good, 799 * 533 * 3).is_ok());
    assert!(matches!(
        decode_limited(&good, 799 * 533 * 3 - 1),
        Err(ImageError::TooLarge {
            width: 799,
            height: 533,
            bytes: 1_277_601,
            ..
        })
    ));
}

fn scene() -> Scene {
    Scene::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/three_objects.toml"
    ))
    .unwrap()
}

fn mjpeg(data: Vec<u8>, w: i32, h: i32, utime: i64) -> image_t {
    image_t {
        utime,
        width: w,
        height: h,
        row_stride: 0,
        pixelformat: image_t::PIXEL_FORMAT_MJPEG,
        size: data.len() as i32,
        data,
        nmetadata: 0,
        metadata: vec![],
    }
}

#[test]
fn the_service_counts_oversized_frames_and_keeps_serving() {
    let scene = scene();
    let mut settings = scene.render_settings();
    settings.blur_sigma = 0.8;
    let img: GrayImage = Renderer::new(settings)
        .unwrap()
        .render(
            &scene.render_objects(),
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
    // handle_image: the hostile frame is a Decode(TooLarge) rejection and counted.
    let mut svc = PerceptionService::new(scene.clone(), Arc::new(ManualClock::new(5))).unwrap();
    let hostile = mjpeg(
        patch_jpeg_size(&photo_jpeg(), 16384, 16384),
        16384,
        16384,
        1,
    );
    assert!(matches!(
        svc.handle_image(&hostile),
        Err(ImageRejected::Decode(ImageError::TooLarge {
            width: 16384,
            height: 16384,
            ..
        }))
    ));
    assert_eq!(svc.images_too_large(), 1);
    // A configured limit below a frame's size refuses it too (GRAY 1280x720 = 921600 bytes).
    let gray = image_t {
        utime: 2,
        width: img.width() as i32,
        height: img.height() as i32,
        row_stride: img.width() as i32,
        pixelformat: image_t::PIXEL_FORMAT_GRAY,
        size: img.as_bytes().len() as i32,
        data: img.as_bytes().to_vec(),
        nmetadata: 0,
        metadata: vec![],
    };
    let mut small = PerceptionService::new(scene.clone(), Arc::new(ManualClock::new(5)))
        .unwrap()
        .with_max_image_bytes(921_599);
    assert!(matches!(
        small.handle_image(&gray),
        Err(ImageRejected::Decode(ImageError::TooLarge {
            bytes: 921_600,
            limit: 921_599,
            ..
        }))
    ));
    assert_eq!(small.images_too_large(), 1);

    // Over the bus: five hostile frames, then a good one; all five counted as errors and in the
    // heartbeat detail, the good one still gives object poses.
    let lcm = Lcm::new("memq://perception-limits-test").unwrap();
    let poses = lcm.subscribe_on(channels::OBJECT_POSES, 10).unwrap();
    let shutdown = Shutdown::manual();
    let stats = Arc::new(ServiceStats::default());
    let server = {
        let (lcm, shutdown, stats) = (lcm.clone(), shutdown.clone(), stats.clone());
        let mut svc =
            PerceptionService::new(scene.clone(), Arc::new(ManualClock::new(77))).unwrap();
        std::thread::spawn(move || run(&lcm, &mut svc, &stats, &shutdown))
    };
    std::thread::sleep(Duration::from_millis(100));
    for i in 0..5 {
        lcm.publish_on(channels::CAMERA_IMAGE, &hostile).unwrap();
        // The service keeps only the newest 2 images: let it take each one.
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        while stats.errors.load(Ordering::Relaxed) <= i && std::time::Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    assert_eq!(stats.errors.load(Ordering::Relaxed), 5);
    let (_, detail) = stats.state();
    assert!(
        detail.contains("JPEG image declares 16384x16384")
            && detail.contains("5 images refused as too large"),
        "{detail}"
    );
    let mut good = gray.clone();
    good.utime = 123;
    lcm.publish_on(channels::CAMERA_IMAGE, &good).unwrap();
    let p = poses.recv_timeout(Duration::from_secs(20)).unwrap().msg;
    shutdown.request();
    server.join().unwrap().unwrap();
    assert_eq!((p.image_utime, p.nobjects), (123, 3));
    let (_, detail) = stats.state();
    assert_eq!(detail, "6 tags, 3 objects; 5 images refused as too large");
    assert_eq!(stats.errors.load(Ordering::Relaxed), 5);
}
