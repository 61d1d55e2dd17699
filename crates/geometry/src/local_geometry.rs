//! Explicit geometric primitives of a neighbourhood (seed paper eq. 11-13), from a PCA of the points
//! around a seed.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

/// Length of [`Primitives::to_vec`] (eq. 13: χ_p, χ_l, χ_s, n (3), κ, ζ, f_rel (3)).
pub const PRIMITIVE_DIM: usize = 11;

/// The explicit feature vector `f_exp` of one seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitives {
    /// Planarity χ_p = ε3 / ε1 (eq. 11; near 0 on planes).
    pub planarity: f64,
    /// Linearity χ_l = (ε1 - ε2) / ε1 (near 1 on edges and rods).
    pub linearity: f64,
    /// Scattering χ_s = ε3 / (ε1 + ε2 + ε3).
    pub scattering: f64,
    /// Normal: the eigenvector of ε3 (sign: towards `view`).
    pub normal: Vector3<f64>,
    /// Curvature κ = ε3 / (ε1 + ε2 + ε3) (eq. 12; equal to χ_s by the paper's definitions).
    pub curvature: f64,
    /// Density ζ = |N_r| / V_r, points per m³ within radius r.
    pub density: f64,
    /// Offset of the seed from its neighbourhood's centroid, m.
    pub offset: Vector3<f64>,
}

impl Primitives {
    /// Eq. 13, concatenated: `[χ_p, χ_l, χ_s, n, κ, ζ, f_rel]`. ζ is returned as log10(1 + ζ) so all
    /// entries have comparable ranges.
    pub fn to_vec(&self) -> [f64; PRIMITIVE_DIM] {
        let n = self.normal;
        let o = self.offset;
        [
            self.planarity,
            self.linearity,
            self.scattering,
            n.x,
            n.y,
            n.z,
            self.curvature,
            (1.0 + self.density).log10(),
            o.x,
            o.y,
            o.z,
        ]
    }
}

/// Primitives of `seed` from its neighbours `nbrs` (the points within `radius`, m). `view` orients the
/// normal (a point the normal should face, e.g. the camera). `None` with fewer than 3 neighbours.
pub fn primitives(
    seed: &Point3<f64>,
    nbrs: &[Point3<f64>],
    radius: f64,
    view: &Point3<f64>,
) -> Option<Primitives> {
    if nbrs.len() < 3 {
        return None;
    }
    let centroid = nbrs.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / nbrs.len() as f64;
    let cov = nbrs.iter().fold(Matrix3::zeros(), |a, p| {
        let d = p.coords - centroid;
        a + d * d.transpose()
    }) / nbrs.len() as f64;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let [e1, e2, e3] = order.map(|i| eig.eigenvalues[i].max(0.0));
    let sum = e1 + e2 + e3;
    if e1 <= 0.0 || sum <= 0.0 {
        return None;
    }
    let mut normal: Vector3<f64> = eig.eigenvectors.column(order[2]).into_owned();
    if normal.dot(&(view - seed)) < 0.0 {
        normal = -normal;
    }
    let volume = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    Some(Primitives {
        planarity: e3 / e1,
        linearity: (e1 - e2) / e1,
        scattering: e3 / sum,
        normal,
        curvature: e3 / sum,
        density: nbrs.len() as f64 / volume,
        offset: seed.coords - centroid,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(f: impl Fn(f64, f64) -> Point3<f64>) -> Vec<Point3<f64>> {
        (-5..=5)
            .flat_map(|i| (-5..=5).map(move |j| (i as f64 * 0.002, j as f64 * 0.002)))
            .map(|(a, b)| f(a, b))
            .collect()
    }

    #[test]
    fn plane_line_and_blob() {
        let view = Point3::new(0.0, 0.0, 1.0);
        let plane = grid(|a, b| Point3::new(a, b, 0.0));
        let p = primitives(&Point3::origin(), &plane, 0.015, &view).unwrap();
        assert!(p.planarity < 1e-9 && p.scattering < 1e-9, "{p:?}");
        assert!((p.normal - Vector3::z()).norm() < 1e-9);
        assert!(p.offset.norm() < 1e-12);
        let line: Vec<Point3<f64>> = (-10..=10)
            .map(|i| Point3::new(i as f64 * 0.001, 0.0, 0.0))
            .collect();
        let l = primitives(&Point3::new(0.01, 0.0, 0.0), &line, 0.015, &view).unwrap();
        assert!((l.linearity - 1.0).abs() < 1e-9);
        assert!((l.offset.x - 0.01).abs() < 1e-12);
        let blob: Vec<Point3<f64>> = (0..512)
            .map(|i| Point3::new((i % 8) as f64, ((i / 8) % 8) as f64, (i / 64) as f64) * 0.001)
            .collect();
        let b = primitives(&Point3::new(0.0035, 0.0035, 0.0035), &blob, 0.01, &view).unwrap();
        assert!((b.scattering - 1.0 / 3.0).abs() < 1e-6 && b.linearity < 1e-6);
        assert!((b.density - 512.0 / (4.0 / 3.0 * std::f64::consts::PI * 1e-6)).abs() < 1.0);
        assert!(primitives(&Point3::origin(), &plane[..2], 0.01, &view).is_none());
    }
}
