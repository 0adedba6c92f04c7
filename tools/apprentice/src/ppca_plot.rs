//! `apprentice ppca show`'s PNG: one row per coordinate; left, `b(s)` (dark line) inside the
//! model's ±2 standard deviations (shaded band: where the band is narrow the demonstrations
//! agreed and the model is stiff); right, the basis functions `W_k(s)` (one colour each).
//! Drawn here with the demo plot's 5x7 font, encoded with `png`.

use std::path::Path;

use apprentice_contract::PpcaModel;

const W: usize = 900;
const ROW_H: usize = 220;
const TOP: usize = 40;
const SCALE: usize = 2;
type Rgb = [u8; 3];
const INK: Rgb = [30, 30, 30];
const BAND: Rgb = [190, 210, 235];
const FRAME: Rgb = [170, 170, 170];
const COLOURS: [Rgb; 6] = [
    [204, 0, 0],
    [52, 101, 164],
    [78, 154, 6],
    [245, 121, 0],
    [117, 80, 123],
    [193, 125, 17],
];

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: Rgb) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            self.set(x.round() as i64, y.round() as i64, c);
            self.set(x.round() as i64, y.round() as i64 + 1, c);
        }
    }
    fn text(&mut self, x: usize, y: usize, s: &str, c: Rgb) {
        let mut cx = x;
        for ch in s.chars() {
            let g = crate::demo::plot::glyph(ch.to_ascii_uppercase());
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (1 << (4 - col)) != 0 {
                        for dy in 0..SCALE {
                            for dx in 0..SCALE {
                                self.set(
                                    (cx + col * SCALE + dx) as i64,
                                    (y + row * SCALE + dy) as i64,
                                    c,
                                );
                            }
                        }
                    }
                }
            }
            cx += 6 * SCALE;
        }
    }
}

/// A panel: pixel box and value range.
struct Panel {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    lo: f64,
    hi: f64,
}

impl Panel {
    fn at(&self, s: f64, v: f64) -> (f64, f64) {
        let span = (self.hi - self.lo).max(1e-12);
        (
            self.x0 + s * (self.x1 - self.x0),
            self.y1 - (v - self.lo) / span * (self.y1 - self.y0),
        )
    }
    fn frame(&self, c: &mut Canvas) {
        let corners = [
            (self.x0, self.y0),
            (self.x1, self.y0),
            (self.x1, self.y1),
            (self.x0, self.y1),
        ];
        for k in 0..4 {
            c.line(corners[k], corners[(k + 1) % 4], FRAME);
        }
    }
}

/// The RGB pixels and size of the plot.
pub fn render(m: &PpcaModel) -> (usize, usize, Vec<u8>) {
    let h = TOP + ROW_H * m.dim() + 20;
    let mut c = Canvas {
        w: W,
        h,
        px: vec![255; W * h * 3],
    };
    c.text(
        10,
        10,
        &format!(
            "{}: {} DEMOS, {} BASIS FUNCTIONS, MEAN AND 2 SD BAND (LEFT), W(S) (RIGHT)",
            m.name,
            m.demos,
            m.components()
        ),
        INK,
    );
    let samples = 200;
    let ss: Vec<f64> = (0..=samples).map(|k| k as f64 / samples as f64).collect();
    for d in 0..m.dim() {
        let top = (TOP + d * ROW_H) as f64;
        let mean: Vec<f64> = ss.iter().map(|&s| m.mean_at(s)[d]).collect();
        let sd: Vec<f64> = ss.iter().map(|&s| m.variance_at(s)[d].sqrt()).collect();
        let lo = mean
            .iter()
            .zip(&sd)
            .map(|(a, b)| a - 2.0 * b)
            .fold(f64::INFINITY, f64::min);
        let hi = mean
            .iter()
            .zip(&sd)
            .map(|(a, b)| a + 2.0 * b)
            .fold(f64::NEG_INFINITY, f64::max);
        let left = Panel {
            x0: 70.0,
            y0: top + 20.0,
            x1: 440.0,
            y1: top + ROW_H as f64 - 20.0,
            lo,
            hi,
        };
        for (k, &s) in ss.iter().enumerate() {
            let (x, ya) = left.at(s, mean[k] + 2.0 * sd[k]);
            let (_, yb) = left.at(s, mean[k] - 2.0 * sd[k]);
            c.line((x, ya), (x, yb), BAND);
            if k > 0 {
                let (xp, yp) = left.at(ss[k - 1], mean[k - 1]);
                let (xq, yq) = left.at(s, mean[k]);
                c.line((xp, yp), (xq, yq), INK);
            }
        }
        left.frame(&mut c);
        let axis = ["X", "Y", "Z"]
            .get(d)
            .map_or(format!("{d}"), |a| a.to_string());
        c.text(10, (top + ROW_H as f64 / 2.0) as usize, &axis, INK);
        c.text(72, (top + 4.0) as usize, &format!("{hi:.3}"), INK);
        c.text(
            72,
            (top + ROW_H as f64 - 16.0) as usize,
            &format!("{lo:.3}"),
            INK,
        );
        // Basis functions.
        let w: Vec<Vec<f64>> = ss.iter().map(|&s| m.basis_at(s)[d].clone()).collect();
        let amp = w.iter().flatten().fold(1e-12f64, |a, x| a.max(x.abs()));
        let right = Panel {
            x0: 500.0,
            y0: top + 20.0,
            x1: 880.0,
            y1: top + ROW_H as f64 - 20.0,
            lo: -amp,
            hi: amp,
        };
        right.frame(&mut c);
        c.line(right.at(0.0, 0.0), right.at(1.0, 0.0), FRAME);
        for kk in 0..m.components() {
            let col = COLOURS[kk % COLOURS.len()];
            for k in 1..ss.len() {
                c.line(
                    right.at(ss[k - 1], w[k - 1][kk]),
                    right.at(ss[k], w[k][kk]),
                    col,
                );
            }
        }
        c.text(502, (top + 4.0) as usize, &format!("MAX {amp:.3}"), INK);
    }
    c.text(70, h - 16, "S = 0", INK);
    c.text(380, h - 16, "S = 1", INK);
    (W, h, c.px)
}

pub fn save(m: &PpcaModel, path: &Path) -> anyhow::Result<()> {
    let (w, h, px) = render(m);
    let file = std::fs::File::create(path)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header()?;
    wr.write_image_data(&px)?;
    wr.finish()?;
    Ok(())
}
