//! tag36h11 tag images from the published code table.
//!
//! Layout (the reference library's): 10x10 cells = a 1-cell white border, a 1-cell black border
//! and the 6x6 data cells. Bit `i` of a code (most significant first) is white when set and sits
//! at cell `(BIT_X[i] + 1, BIT_Y[i] + 1)` (column, row) of the 10x10 grid. Columns run along the
//! tag frame's x axis and rows along its y axis; the tag size is the edge of the black square
//! (8 cells), so a cell is `size / 8`.

use crate::tag36h11::{BIT_X, BIT_Y, CODES, NBITS, TOTAL_WIDTH, WIDTH_AT_BORDER};
use nalgebra::Point3;

/// Number of tag36h11 ids.
pub const TAG36H11_COUNT: usize = CODES.len();

/// Cells of one tag: `cells[row][col]`, true = white.
pub type TagCells = [[bool; TOTAL_WIDTH]; TOTAL_WIDTH];

/// The 10x10 cell grid of tag36h11 `id`, or `None` if the id is not in the table.
pub fn tag36h11_cells(id: u32) -> Option<TagCells> {
    let code = *CODES.get(id as usize)?;
    let mut cells = [[false; TOTAL_WIDTH]; TOTAL_WIDTH];
    let border_start = (TOTAL_WIDTH - WIDTH_AT_BORDER) / 2;
    for (i, row) in cells.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            let outer = i == 0 || j == 0 || i == TOTAL_WIDTH - 1 || j == TOTAL_WIDTH - 1;
            *cell = outer;
        }
    }
    for i in 0..NBITS {
        if code & (1u64 << (NBITS - 1 - i)) != 0 {
            let row = usize::from(BIT_Y[i]) + border_start;
            let col = usize::from(BIT_X[i]) + border_start;
            cells[row][col] = true;
        }
    }
    Some(cells)
}

/// Edge of the whole tag (white border included) for a tag of black-square edge `size`.
pub fn tag_outer_size(size: f64) -> f64 {
    size * TOTAL_WIDTH as f64 / WIDTH_AT_BORDER as f64
}

/// Corners of a tag of edge `size` in its own frame, in the AprilTag detector's corner order:
/// (-s, +s), (+s, +s), (+s, -s), (-s, -s) with s = size / 2 (tag frame x right, y down, z into
/// the tag).
pub fn tag_corners_in_tag_frame(size: f64) -> [Point3<f64>; 4] {
    let s = size / 2.0;
    [
        Point3::new(-s, s, 0.0),
        Point3::new(s, s, 0.0),
        Point3::new(s, -s, 0.0),
        Point3::new(-s, -s, 0.0),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize)]
    struct Table {
        family: String,
        nbits: usize,
        total_width: usize,
        width_at_border: usize,
        codes: Vec<String>,
        bit_x: Vec<u8>,
        bit_y: Vec<u8>,
    }

    #[test]
    fn table_matches_json() {
        let t: Table = serde_json::from_str(include_str!("../data/tag36h11.json")).unwrap();
        assert_eq!(t.family, "tag36h11");
        assert_eq!(
            (t.nbits, t.total_width, t.width_at_border),
            (NBITS, TOTAL_WIDTH, WIDTH_AT_BORDER)
        );
        let codes: Vec<u64> = t
            .codes
            .iter()
            .map(|c| u64::from_str_radix(c.trim_start_matches("0x"), 16).unwrap())
            .collect();
        assert_eq!(codes, CODES.to_vec());
        assert_eq!(t.bit_x, BIT_X.to_vec());
        assert_eq!(t.bit_y, BIT_Y.to_vec());
        assert_eq!(TAG36H11_COUNT, 587);
    }

    #[test]
    fn cells_have_borders_and_code_bits() {
        let cells = tag36h11_cells(0).unwrap();
        let white: usize = cells.iter().flatten().filter(|c| **c).count();
        let ones = CODES[0].count_ones() as usize;
        assert_eq!(white, 36 + ones);
        assert!(cells[1].iter().skip(1).take(8).all(|c| !c));
        assert!(tag36h11_cells(587).is_none());
    }
}
