//! The AprilTag detector settings a scene file carries (`[detector]`) and the tag family names.
//! The detector itself (the C library) is apprentice-perception's; these are plain data so that
//! the simulator reads the same file without linking it.

use crate::error::{DetectorConfigError, UnknownFamily};
use serde::{Deserialize, Serialize};

/// Tag families of the AprilTag C library.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Family {
    #[serde(rename = "tag36h11")]
    Tag36h11,
    #[serde(rename = "tag25h9")]
    Tag25h9,
    #[serde(rename = "tag16h5")]
    Tag16h5,
    #[serde(rename = "tagCircle21h7")]
    TagCircle21h7,
    #[serde(rename = "tagCircle49h12")]
    TagCircle49h12,
    #[serde(rename = "tagCustom48h12")]
    TagCustom48h12,
    #[serde(rename = "tagStandard41h12")]
    TagStandard41h12,
    #[serde(rename = "tagStandard52h13")]
    TagStandard52h13,
}

const FAMILY_NAMES: &str = "tag36h11, tag25h9, tag16h5, tagCircle21h7, tagCircle49h12, \
                            tagCustom48h12, tagStandard41h12, tagStandard52h13";

impl Family {
    pub const ALL: [Family; 8] = [
        Family::Tag36h11,
        Family::Tag25h9,
        Family::Tag16h5,
        Family::TagCircle21h7,
        Family::TagCircle49h12,
        Family::TagCustom48h12,
        Family::TagStandard41h12,
        Family::TagStandard52h13,
    ];

    /// The name the C library and the config files use.
    pub fn name(self) -> &'static str {
        match self {
            Family::Tag36h11 => "tag36h11",
            Family::Tag25h9 => "tag25h9",
            Family::Tag16h5 => "tag16h5",
            Family::TagCircle21h7 => "tagCircle21h7",
            Family::TagCircle49h12 => "tagCircle49h12",
            Family::TagCustom48h12 => "tagCustom48h12",
            Family::TagStandard41h12 => "tagStandard41h12",
            Family::TagStandard52h13 => "tagStandard52h13",
        }
    }
}

impl std::fmt::Display for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Family {
    type Err = UnknownFamily;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Family::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| UnknownFamily {
                name: s.to_string(),
                known: FAMILY_NAMES,
            })
    }
}

/// Detector settings. Defaults are the C library's except `decimate` (see below).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// Families to look for. Default `["tag36h11"]`.
    pub families: Vec<Family>,
    /// Quad detection on an image decimated by this factor (`quad_decimate`); corners are then
    /// refined on the full image when `refine_edges`. Default 2.0 (C default).
    pub decimate: f32,
    /// Gaussian blur (> 0) or sharpening (< 0) sigma in pixels before quad detection
    /// (`quad_sigma`). Default 0.0.
    pub sigma: f32,
    /// Snap quad edges to strong gradients on the full image (`refine_edges`). Default true.
    pub refine_edges: bool,
    /// Sharpening of the decoded bit grid (`decode_sharpening`). Default 0.25.
    pub decode_sharpening: f64,
    /// Worker threads (`nthreads`). Default 1.
    pub threads: u32,
    /// Bit errors corrected when decoding (`bits_corrected`, 0..=3). Default 2.
    pub max_hamming: u32,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            families: vec![Family::Tag36h11],
            decimate: 2.0,
            sigma: 0.0,
            refine_edges: true,
            decode_sharpening: 0.25,
            threads: 1,
            max_hamming: 2,
        }
    }
}

impl DetectorConfig {
    pub fn validate(&self) -> Result<(), DetectorConfigError> {
        let bad = |name, value: f64, reason| {
            Err(DetectorConfigError {
                name,
                value,
                reason,
            })
        };
        if !(self.decimate >= 1.0 && self.decimate <= 16.0) {
            return bad("decimate", self.decimate.into(), "must be in 1..=16");
        }
        if !self.sigma.is_finite() || self.sigma.abs() > 20.0 {
            return bad("sigma", self.sigma.into(), "must be finite, |sigma| <= 20");
        }
        if !(0.0..=10.0).contains(&self.decode_sharpening) {
            return bad(
                "decode_sharpening",
                self.decode_sharpening,
                "must be in 0..=10",
            );
        }
        if !(1..=64).contains(&self.threads) {
            return bad("threads", self.threads.into(), "must be in 1..=64");
        }
        if self.max_hamming > 3 {
            return bad("max_hamming", self.max_hamming.into(), "must be in 0..=3");
        }
        if self.families.is_empty() {
            return bad("families", 0.0, "at least one family is needed");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn family_names_round_trip_and_unknown_ones_are_named() {
        for f in Family::ALL {
            assert_eq!(f.name().parse::<Family>().unwrap(), f);
            assert_eq!(f.to_string(), f.name());
        }
        assert_eq!(
            "tag99".parse::<Family>(),
            Err(UnknownFamily {
                name: "tag99".into(),
                known: FAMILY_NAMES
            })
        );
    }

    #[test]
    fn settings_out_of_range_are_named() {
        assert_eq!(DetectorConfig::default().validate(), Ok(()));
        let bad = |c: DetectorConfig| c.validate().unwrap_err().name;
        let d = DetectorConfig::default;
        assert_eq!(
            bad(DetectorConfig {
                decimate: 0.5,
                ..d()
            }),
            "decimate"
        );
        assert_eq!(
            bad(DetectorConfig {
                sigma: f32::NAN,
                ..d()
            }),
            "sigma"
        );
        assert_eq!(bad(DetectorConfig { threads: 0, ..d() }), "threads");
        assert_eq!(
            bad(DetectorConfig {
                max_hamming: 4,
                ..d()
            }),
            "max_hamming"
        );
        assert_eq!(
            bad(DetectorConfig {
                families: vec![],
                ..d()
            }),
            "families"
        );
    }
}
