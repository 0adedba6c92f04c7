//! The demo's result as a PNG bar chart (Table I as a picture): per task, the successes out of
//! the trials as a filled bar, the trials whose plans all solved as an outline, the
//! interventions written above. Drawn here (a 5x7 pixel font, no plotting crate) and encoded
//! with `png`.

use std::path::Path;

const W: usize = 800;
const H: usize = 480;
const SCALE: usize = 2;

type Rgb = [u8; 3];
const INK: Rgb = [30, 30, 30];
const GRID: Rgb = [225, 225, 225];
/// Bar colour of the successes.
pub const BAR: Rgb = [52, 101, 164];
const PLANNED: Rgb = [150, 150, 150];

struct Canvas {
    px: Vec<u8>,
}

impl Canvas {
    fn new() -> Canvas {
        Canvas {
            px: vec![255; W * H * 3],
        }
    }
    fn set(&mut self, x: usize, y: usize, c: Rgb) {
        if x < W && y < H {
            let i = (y * W + x) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    fn rect(&mut self, x0: usize, y0: usize, x1: usize, y1: usize, c: Rgb) {
        for y in y0..y1.min(H) {
            for x in x0..x1.min(W) {
                self.set(x, y, c);
            }
        }
    }
    fn outline(&mut self, x0: usize, y0: usize, x1: usize, y1: usize, c: Rgb) {
        for x in x0..x1 {
            self.set(x, y0, c);
            self.set(x, y1.saturating_sub(1), c);
        }
        for y in y0..y1 {
            self.set(x0, y, c);
            self.set(x1.saturating_sub(1), y, c);
        }
    }
    /// Text (upper-cased) with its top-left corner at (x, y); returns the width drawn.
    fn text(&mut self, x: usize, y: usize, s: &str, c: Rgb) -> usize {
        let mut cx = x;
        for ch in s.chars() {
            let g = glyph(ch.to_ascii_uppercase());
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (1 << (4 - col)) != 0 {
                        self.rect(
                            cx + col * SCALE,
                            y + row * SCALE,
                            cx + (col + 1) * SCALE,
                            y + (row + 1) * SCALE,
                            c,
                        );
                    }
                }
            }
            cx += 6 * SCALE;
        }
        cx - x
    }
    fn text_centred(&mut self, xc: usize, y: usize, s: &str, c: Rgb) {
        let w = s.chars().count() * 6 * SCALE;
        self.text(xc.saturating_sub(w / 2), y, s, c);
    }
}

/// The classic 5x7 dot-matrix glyphs (rows top to bottom, bit 4 = leftmost column).
pub(crate) fn glyph(c: char) -> [u8; 7] {
    match c {
        'A' => [14, 17, 17, 31, 17, 17, 17],
        'B' => [30, 17, 17, 30, 17, 17, 30],
        'C' => [14, 17, 16, 16, 16, 17, 14],
        'D' => [28, 18, 17, 17, 17, 18, 28],
        'E' => [31, 16, 16, 30, 16, 16, 31],
        'F' => [31, 16, 16, 30, 16, 16, 16],
        'G' => [14, 17, 16, 23, 17, 17, 15],
        'H' => [17, 17, 17, 31, 17, 17, 17],
        'I' => [14, 4, 4, 4, 4, 4, 14],
        'J' => [7, 2, 2, 2, 2, 18, 12],
        'K' => [17, 18, 20, 24, 20, 18, 17],
        'L' => [16, 16, 16, 16, 16, 16, 31],
        'M' => [17, 27, 21, 21, 17, 17, 17],
        'N' => [17, 17, 25, 21, 19, 17, 17],
        'O' => [14, 17, 17, 17, 17, 17, 14],
        'P' => [30, 17, 17, 30, 16, 16, 16],
        'Q' => [14, 17, 17, 17, 21, 18, 13],
        'R' => [30, 17, 17, 30, 20, 18, 17],
        'S' => [15, 16, 16, 14, 1, 1, 30],
        'T' => [31, 4, 4, 4, 4, 4, 4],
        'U' => [17, 17, 17, 17, 17, 17, 14],
        'V' => [17, 17, 17, 17, 17, 10, 4],
        'W' => [17, 17, 17, 21, 21, 21, 10],
        'X' => [17, 17, 10, 4, 10, 17, 17],
        'Y' => [17, 17, 17, 10, 4, 4, 4],
        'Z' => [31, 1, 2, 4, 8, 16, 31],
        '0' => [14, 17, 19, 21, 25, 17, 14],
        '1' => [4, 12, 4, 4, 4, 4, 14],
        '2' => [14, 17, 1, 2, 4, 8, 31],
        '3' => [31, 2, 4, 2, 1, 17, 14],
        '4' => [2, 6, 10, 18, 31, 2, 2],
        '5' => [31, 16, 30, 1, 1, 17, 14],
        '6' => [6, 8, 16, 30, 17, 17, 14],
        '7' => [31, 1, 2, 4, 8, 8, 8],
        '8' => [14, 17, 17, 14, 17, 17, 14],
        '9' => [14, 17, 17, 15, 1, 2, 12],
        '-' => [0, 0, 0, 31, 0, 0, 0],
        ':' => [0, 12, 12, 0, 12, 12, 0],
        '/' => [0, 1, 2, 4, 8, 16, 0],
        '.' => [0, 0, 0, 0, 0, 12, 12],
        ',' => [0, 0, 0, 0, 12, 4, 8],
        '(' => [2, 4, 8, 8, 8, 4, 2],
        ')' => [8, 4, 2, 2, 2, 4, 8],
        '=' => [0, 0, 31, 0, 31, 0, 0],
        '_' => [0, 0, 0, 0, 0, 0, 31],
        _ => [0; 7],
    }
}

/// Plot area: left, top, right, bottom (pixels).
pub const AREA: (usize, usize, usize, usize) = (70, 110, 780, 400);

/// Renders the demo result (the JSON `apprentice demo` saves) as a PNG at `path`.
pub fn save(result: &serde_json::Value, path: &Path) -> anyhow::Result<()> {
    let px = render(result);
    let file = std::fs::File::create(path)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), W as u32, H as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header()?;
    w.write_image_data(&px)?;
    w.finish()?;
    Ok(())
}

/// The RGB pixels (row-major, 3 bytes each) of the chart.
pub fn render(result: &serde_json::Value) -> Vec<u8> {
    let mut c = Canvas::new();
    let s = |k: &str| result[k].as_str().unwrap_or("").to_string();
    c.text(20, 14, &format!("{} {}", s("robot"), s("mode")), INK);
    let planner = match s("planner").as_str() {
        "" | "attract" => String::new(),
        p => format!(", PLANNER {p}"),
    };
    let sub = format!(
        "TRACKING ERROR {}, ABLATION {}{planner}, SEED {}",
        s("tracking_error"),
        s("ablation"),
        result["seed"].as_u64().unwrap_or(0)
    );
    c.text(20, 38, &sub, INK);
    let tasks: Vec<&serde_json::Value> = result["tasks"].as_array().into_iter().flatten().collect();
    let trials = tasks
        .iter()
        .filter_map(|t| t["trials"].as_u64())
        .max()
        .unwrap_or(1)
        .max(1) as usize;
    let (l, t, r, b) = AREA;
    let y_of = |v: usize| b - (b - t) * v / trials;
    // a grid line per trial (per 10 % beyond 20 trials), a label every other line
    let step = if trials <= 20 { 1 } else { trials.div_ceil(10) };
    for (k, v) in (0..=trials).step_by(step).enumerate() {
        let y = y_of(v);
        c.rect(l, y, r, y + 1, GRID);
        if k % 2 == 0 || v == trials {
            c.text(
                l - 10 - 12 * v.to_string().len(),
                y - 7,
                &v.to_string(),
                INK,
            );
        }
    }
    c.rect(l, t, l + 1, b, INK);
    c.rect(l, b, r, b + 1, INK);
    let n = tasks.len().max(1);
    let slot = (r - l) / n;
    for (i, task) in tasks.iter().enumerate() {
        let get = |k: &str| task[k].as_u64().unwrap_or(0) as usize;
        let (succ, planned, ntr, iv) = (
            get("successes"),
            get("planned"),
            get("trials"),
            get("interventions"),
        );
        let xc = l + slot * i + slot / 2;
        let half = (slot / 4).min(60);
        c.outline(xc - half - 3, y_of(planned), xc + half + 3, b + 1, PLANNED);
        c.rect(xc - half, y_of(succ), xc + half, b, BAR);
        c.text_centred(
            xc,
            y_of(succ).saturating_sub(40),
            &format!("{succ}/{ntr}"),
            INK,
        );
        c.text_centred(xc, y_of(succ).saturating_sub(20), &format!("INT {iv}"), INK);
        let name = format!(
            "{} {}",
            task["task"].as_u64().unwrap_or(0),
            task["name"].as_str().unwrap_or("")
        );
        c.text_centred(xc, b + 12, &name, INK);
    }
    c.rect(l, 440, l + 24, 454, BAR);
    let wdt = c.text(l + 32, 441, "SUCCESSES (SIMULATOR CHECKS)", INK);
    c.outline(l + 60 + wdt, 440, l + 84 + wdt, 454, PLANNED);
    c.text(l + 92 + wdt, 441, "PLANNED", INK);
    c.px
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn result() -> serde_json::Value {
        serde_json::json!({
            "robot": "dual_arm", "mode": "shared", "seed": 0, "tracking_error": "field:0.01",
            "ablation": "none",
            "tasks": [
                {"task": 1, "name": "pick-drop", "trials": 10, "planned": 10, "successes": 10, "interventions": 0},
                {"task": 2, "name": "extract", "trials": 10, "planned": 10, "successes": 5, "interventions": 3},
                {"task": 3, "name": "door-button", "trials": 10, "planned": 8, "successes": 0, "interventions": 2},
            ]
        })
    }

    /// Height (pixels) of the bar colour in the column through a task's bar centre.
    fn bar_height(px: &[u8], task: usize, tasks: usize) -> usize {
        let (l, _, r, _) = AREA;
        let x = l + (r - l) / tasks * task + (r - l) / tasks / 2;
        (0..H)
            .filter(|&y| {
                let i = (y * W + x) * 3;
                px[i..i + 3] == BAR
            })
            .count()
    }

    #[test]
    fn bars_are_as_tall_as_the_successes() {
        let px = render(&result());
        let (_, t, _, b) = AREA;
        let full = b - t;
        assert_eq!(bar_height(&px, 0, 3), full);
        assert_eq!(bar_height(&px, 1, 3), full / 2);
        assert_eq!(bar_height(&px, 2, 3), 0);
    }

    #[test]
    fn the_file_is_a_png_other_decoders_read() {
        let dir = std::env::temp_dir().join(format!("apprentice-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.png");
        save(&result(), &p).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&p).unwrap()));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (W as u32, H as u32));
        assert_eq!(&buf[..info.buffer_size()], &render(&result())[..]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
