//! The approach-direction classes: a Fibonacci lattice of `CLASSES` unit vectors, exactly as
//! the released Sim-Grasp loader builds it. Candidates, scores and training all use it.

pub const CLASSES: usize = 800;

/// Direction `i` of an `n`-point lattice: z = (2i+1)/n − 1, x = √(1−z²)·cos(2πiφ),
/// y = √(1−z²)·sin(2πiφ), φ = (√5−1)/2.
pub fn direction(i: usize, n: usize) -> [f64; 3] {
    let phi = (5f64.sqrt() - 1.0) / 2.0;
    let z = (2.0 * i as f64 + 1.0) / n as f64 - 1.0;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let a = 2.0 * std::f64::consts::PI * i as f64 * phi;
    [r * a.cos(), r * a.sin(), z]
}

/// The class of `v` (any length > 0): the lattice direction with the largest dot product;
/// ties go to the lower index.
pub fn nearest(v: [f64; 3], n: usize) -> usize {
    let mut best = (f64::NEG_INFINITY, 0);
    for i in 0..n {
        let d = direction(i, n);
        let dot = d[0] * v[0] + d[1] * v[1] + d[2] * v[2];
        if dot > best.0 {
            best = (dot, i);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_points_are_unit_and_their_own_class() {
        for i in 0..CLASSES {
            let d = direction(i, CLASSES);
            assert!(((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - 1.0).abs() < 1e-12);
            assert_eq!(nearest(d, CLASSES), i);
        }
        // Pinned values of the released definition.
        let d = direction(0, CLASSES);
        assert!(
            (d[2] - (1.0 / 800.0 - 1.0)).abs() < 1e-15
                && (d[0] - (1.0 - d[2] * d[2]).sqrt()).abs() < 1e-15
        );
        assert_eq!(nearest([0.0, 0.0, 1.0], CLASSES), 799);
        assert_eq!(nearest([0.0, 0.0, -5.0], CLASSES), 0);
    }
}
