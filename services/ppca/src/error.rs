/// Why a set of demonstrations cannot be learned. Indices are 0-based positions in the set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PpcaError {
    #[error("PPCA needs at least 2 demonstrations, got {found}")]
    TooFewDemos { found: usize },
    #[error("resampling to {points} points: at least 2 are needed")]
    TooFewPoints { points: usize },
    #[error("demonstration {demo} has {points} points, at least 2 are needed")]
    TooShort { demo: usize, points: usize },
    #[error("demonstration {demo}: its first point has no coordinates")]
    EmptyPoint { demo: usize },
    #[error(
        "demonstration {demo}, point {point}: {found} coordinates, demonstration 0 has {expected}"
    )]
    DimensionMismatch {
        demo: usize,
        point: usize,
        expected: usize,
        found: usize,
    },
    #[error("demonstration {demo}, point {point}, coordinate {coordinate}: not a finite number")]
    NonFinite {
        demo: usize,
        point: usize,
        coordinate: usize,
    },
    #[error("demonstration {demo} has zero length (every point the same)")]
    ZeroLength { demo: usize },
    #[error("the {demos} demonstrations are identical after resampling and alignment (total variance {variance:e}): nothing to learn")]
    IdenticalDemos { demos: usize, variance: f64 },
    #[error("{requested} components requested; {demos} demonstrations give at most {max}")]
    TooManyComponents {
        requested: usize,
        demos: usize,
        max: usize,
    },
    #[error("explained-variance fraction must be in (0, 1], got {0}")]
    BadFraction(f64),
    #[error("projection: {found} values, the model has {expected} (points x dim)")]
    WrongLength { expected: usize, found: usize },
    #[error("faer's eigendecomposition of the demonstrations' Gram matrix did not converge")]
    Eigen,
}
