//! Signed distance fields on a regular grid, with dex-net's lookup semantics.
//!
//! The official evaluator measures force closure on each object's `textured.sdf`; to give identical
//! scores, lookups here reproduce dex-net's `Sdf3D` exactly: trilinear interpolation whose out-of-grid
//! corners count as 0, coordinates on the upper face clamped to the last voxel, and, for a point outside
//! the grid, the distance to a surface voxel plus that voxel's value (see [`OutOfGrid`]). Points pass
//! through `f32` on their way into and out of the grid, as they do in autolab_core's point clouds.

use std::io::{BufWriter, Write};
use std::path::Path;

use std::sync::Arc;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};

use crate::error::GeometryError;

/// Number of surface voxels dex-net samples (with replacement) to answer out-of-grid lookups.
pub const OUT_OF_GRID_SAMPLES: usize = 1000;
/// Radius of the neighbourhood sampled for a surface normal, grid units (dex-net's `delta`).
const NORMAL_RADIUS_GRID: f64 = 1.5;
/// Step used to orient a normal outward, grid units.
const NORMAL_ORIENT_STEP_GRID: f64 = 0.01;

/// How a lookup outside the grid is answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutOfGrid {
    /// The official behaviour: the nearest of [`OUT_OF_GRID_SAMPLES`] surface voxels drawn with
    /// replacement. dex-net draws them unseeded (so its scores can vary run to run); here the draw is
    /// seeded, which keeps the same approximation and makes it repeatable.
    SampledSurface {
        /// Seed of the draw.
        seed: u64,
    },
    /// Deterministic and exact: the nearest of all surface voxels.
    AllSurface,
}

impl Default for OutOfGrid {
    fn default() -> Self {
        OutOfGrid::SampledSurface { seed: 0 }
    }
}

/// A point in grid coordinates (voxel units; voxel `ijk` sits at integer coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridPoint(pub Vector3<f64>);

/// A signed distance field: negative inside, metres, on a `dims` grid.
#[derive(Debug, Clone)]
pub struct Sdf {
    dims: [usize; 3],
    origin: Vector3<f64>,
    resolution: f64,
    /// Values with `i` fastest: `data[i + nx * (j + ny * k)]`.
    data: Vec<f64>,
    surface_thresh: f64,
    /// Surface voxels that answer out-of-grid lookups.
    out_of_grid_pool: Vec<[usize; 3]>,
    /// k-d tree over the pool (the same nearest voxel as a scan, found in logarithmic time).
    pool_tree: Arc<ImmutableKdTree<f64, 3>>,
}

impl Sdf {
    /// Builds an SDF from its grid. `data` is `i`-fastest and must hold `nx·ny·nz` values.
    pub fn new(
        dims: [usize; 3],
        origin: Vector3<f64>,
        resolution: f64,
        data: Vec<f64>,
        out_of_grid: OutOfGrid,
    ) -> Result<Self, String> {
        let n = dims[0] * dims[1] * dims[2];
        if dims.iter().any(|&d| d < 2) {
            return Err(format!(
                "grid dims {dims:?} must be at least 2 in every axis"
            ));
        }
        if data.len() != n {
            return Err(format!(
                "expected {n} values for dims {dims:?}, found {}",
                data.len()
            ));
        }
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(format!("resolution must be positive, found {resolution}"));
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(format!("value {i} is not finite ({})", data[i]));
        }
        let surface_thresh = resolution * 2f64.sqrt() / 2.0;
        let mut surface = Vec::new();
        // dex-net lists surface voxels in C order of its (x, y, z) array: i slowest.
        for i in 0..dims[0] {
            for j in 0..dims[1] {
                for k in 0..dims[2] {
                    if data[i + dims[0] * (j + dims[1] * k)].abs() < surface_thresh {
                        surface.push([i, j, k]);
                    }
                }
            }
        }
        if surface.is_empty() {
            return Err("no voxel lies on the surface (|sdf| < resolution·√2/2)".into());
        }
        let out_of_grid_pool = match out_of_grid {
            OutOfGrid::AllSurface => surface,
            OutOfGrid::SampledSurface { seed } => {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                (0..OUT_OF_GRID_SAMPLES)
                    .map(|_| surface[rng.random_range(0..surface.len())])
                    .collect()
            }
        };
        let coords: Vec<[f64; 3]> = out_of_grid_pool
            .iter()
            .map(|s| s.map(|v| v as f64))
            .collect();
        let pool_tree = Arc::new(ImmutableKdTree::new_from_slice(&coords));
        Ok(Self {
            dims,
            origin,
            resolution,
            data,
            surface_thresh,
            out_of_grid_pool,
            pool_tree,
        })
    }

    /// Samples `f` (object frame → signed distance, m) at every voxel of a grid.
    pub fn from_fn(
        dims: [usize; 3],
        origin: Vector3<f64>,
        resolution: f64,
        mut f: impl FnMut(&Point3<f64>) -> f64,
        out_of_grid: OutOfGrid,
    ) -> Result<Self, String> {
        let mut data = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    data.push(f(&Point3::from(
                        origin + resolution * Vector3::new(i as f64, j as f64, k as f64),
                    )));
                }
            }
        }
        Self::new(dims, origin, resolution, data, out_of_grid)
    }

    /// An axis-aligned box centred at the origin with half extents `half`, on a grid reaching `margin`
    /// beyond it, plus uniform noise of amplitude `noise` (m) drawn from `seed`. A little noise (1e-6 m)
    /// keeps the official zero-crossing quirk from rejecting contacts on its flat faces.
    pub fn cuboid(
        half: Vector3<f64>,
        resolution: f64,
        margin: f64,
        noise: f64,
        seed: u64,
        out_of_grid: OutOfGrid,
    ) -> Result<Self, String> {
        let origin = -(half + Vector3::repeat(margin));
        let dims =
            [0, 1, 2].map(|a| ((2.0 * (half[a] + margin)) / resolution).round() as usize + 1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let exact = |p: &Point3<f64>| {
            let q = p.coords.abs() - half;
            q.map(|v| v.max(0.0)).norm() + q.max().min(0.0)
        };
        Self::from_fn(
            dims,
            origin,
            resolution,
            |p| {
                exact(p)
                    + if noise > 0.0 {
                        noise * rng.random_range(-1.0..1.0)
                    } else {
                        0.0
                    }
            },
            out_of_grid,
        )
    }

    /// Reads the official text format: `nx ny nz` / `ox oy oz` / `resolution` / `nx·ny·nz` values, `k`
    /// outermost and `i` innermost.
    pub fn read_text(path: &Path, out_of_grid: OutOfGrid) -> Result<Self, GeometryError> {
        let text = std::fs::read_to_string(path).map_err(|source| GeometryError::Io {
            path: path.into(),
            source,
        })?;
        Self::parse_text(&text, out_of_grid).map_err(|message| GeometryError::Sdf {
            path: path.into(),
            message,
        })
    }

    /// Parses the text format (see [`Sdf::read_text`]).
    pub fn parse_text(text: &str, out_of_grid: OutOfGrid) -> Result<Self, String> {
        let mut lines = text.lines().enumerate();
        let mut header = |what: &str| -> Result<(usize, Vec<&str>), String> {
            let (n, l) = lines.next().ok_or_else(|| format!("missing {what} line"))?;
            Ok((n + 1, l.split_whitespace().collect()))
        };
        let (ln, dims) = header("dims")?;
        let dims: Vec<usize> = dims
            .iter()
            .map(|s| s.parse::<usize>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("line {ln}: bad dims: {e}"))?;
        let (ln, origin) = header("origin")?;
        let origin: Vec<f64> = origin
            .iter()
            .map(|s| s.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("line {ln}: bad origin: {e}"))?;
        let (ln, res) = header("resolution")?;
        if dims.len() != 3 || origin.len() != 3 || res.len() != 1 {
            return Err(format!(
                "header must be 3 dims, 3 origin values and 1 resolution (near line {ln})"
            ));
        }
        let resolution: f64 = res[0]
            .parse()
            .map_err(|e| format!("line {ln}: bad resolution: {e}"))?;
        let n = dims[0]
            .checked_mul(dims[1])
            .and_then(|n| n.checked_mul(dims[2]))
            .ok_or_else(|| format!("dims {dims:?} overflow"))?;
        // Each value takes at least two bytes of text: a header that lies about the grid must not
        // reserve more than the text can hold.
        let mut data = Vec::with_capacity(n.min(text.len() / 2));
        for (i, l) in lines {
            let l = l.trim();
            if l.is_empty() {
                continue;
            }
            data.push(
                l.parse::<f64>()
                    .map_err(|e| format!("line {}: bad value {l:?}: {e}", i + 1))?,
            );
        }
        Self::new(
            [dims[0], dims[1], dims[2]],
            Vector3::new(origin[0], origin[1], origin[2]),
            resolution,
            data,
            out_of_grid,
        )
    }

    /// Writes the official text format (9 decimals, as graspnetAPI's files).
    pub fn write_text(&self, path: &Path) -> Result<(), GeometryError> {
        let io = |source| GeometryError::Io {
            path: path.into(),
            source,
        };
        let mut w = BufWriter::new(std::fs::File::create(path).map_err(io)?);
        let [nx, ny, nz] = self.dims;
        let o = self.origin;
        write!(
            w,
            "{nx} {ny} {nz}\n{:.6} {:.6} {:.6}\n{:.6}\n",
            o.x, o.y, o.z, self.resolution
        )
        .map_err(io)?;
        for v in &self.data {
            writeln!(w, "{v:.9}").map_err(io)?;
        }
        w.flush().map_err(io)
    }

    /// Grid size `[nx, ny, nz]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Object-frame position of voxel (0, 0, 0), m.
    pub fn origin(&self) -> Vector3<f64> {
        self.origin
    }

    /// Voxel size, m.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// `|sdf|` below which a point counts as on the surface, m (`resolution·√2/2`).
    pub fn surface_thresh(&self) -> f64 {
        self.surface_thresh
    }

    /// A length in metres expressed in voxels (dex-net's scalar transform).
    pub fn length_to_grid(&self, metres: f64) -> f64 {
        (1.0 / self.resolution) * metres
    }

    /// Object frame → grid coordinates.
    pub fn to_grid(&self, p: &Point3<f64>) -> GridPoint {
        let s = 1.0 / self.resolution;
        let f = p.coords.map(|v| f64::from(v as f32));
        GridPoint(f * s + (-(self.origin * s)))
    }

    /// Grid coordinates → object frame.
    pub fn to_object(&self, g: &GridPoint) -> Point3<f64> {
        let f = g.0.map(|v| f64::from(v as f32));
        Point3::from(f * self.resolution + self.origin)
    }

    fn at(&self, i: usize, j: usize, k: usize) -> f64 {
        self.data[i + self.dims[0] * (j + self.dims[1] * k)]
    }

    fn is_out_of_bounds(&self, c: &Vector3<f64>) -> bool {
        (0..3).any(|a| c[a] < 0.0 || c[a] >= self.dims[a] as f64)
    }

    /// Signed distance at a grid point, m (dex-net `Sdf3D.__getitem__`).
    pub fn value(&self, g: &GridPoint) -> f64 {
        let c = g.0;
        if self.is_out_of_bounds(&c) {
            return self.out_of_grid_value(g);
        }
        let b = Vector3::from_fn(|a, _| c[a].min((self.dims[a] - 1) as f64).max(0.0));
        let lo = b.map(f64::floor);
        // Corner order and accumulation as dex-net's `points_buf_` tables, so sums round the same way.
        const HI: [[bool; 3]; 8] = [
            [false, false, false],
            [true, false, false],
            [false, true, false],
            [false, false, true],
            [true, true, false],
            [false, true, true],
            [true, false, true],
            [true, true, true],
        ];
        let mut sd = 0.0;
        for hi in HI {
            let p = Vector3::from_fn(|a, _| if hi[a] { lo[a] + 1.0 } else { lo[a] });
            let v = if self.is_out_of_bounds(&p) {
                0.0
            } else {
                self.at(p.x as usize, p.y as usize, p.z as usize)
            };
            let w =
                (1.0 - (p.x - b.x).abs()) * (1.0 - (p.y - b.y).abs()) * (1.0 - (p.z - b.z).abs());
            sd += w * v;
        }
        sd
    }

    fn out_of_grid_value(&self, g: &GridPoint) -> f64 {
        let q = [g.0.x, g.0.y, g.0.z];
        // The tree finds the nearest distance; among the pool entries at that distance the first one
        // wins, as numpy's `argmin` over the pool does (ties are common on grid-aligned queries).
        let nearest = self.pool_tree.nearest_one::<SquaredEuclidean>(&q);
        let norm = |i: usize| {
            let s = self.out_of_grid_pool[i];
            (Vector3::new(s[0] as f64, s[1] as f64, s[2] as f64) - g.0).norm()
        };
        let d = norm(nearest.item as usize);
        let reach = (d * (1.0 + 1e-9) + 1e-12).powi(2);
        let first = self
            .pool_tree
            .within_unsorted::<SquaredEuclidean>(&q, reach)
            .into_iter()
            .map(|n| n.item as usize)
            .fold((f64::INFINITY, usize::MAX), |best, i| {
                let di = norm(i);
                if di < best.0 || (di == best.0 && i < best.1) {
                    (di, i)
                } else {
                    best
                }
            })
            .1;
        let s = self.out_of_grid_pool[if first == usize::MAX {
            nearest.item as usize
        } else {
            first
        }];
        let surface = GridPoint(Vector3::new(s[0] as f64, s[1] as f64, s[2] as f64));
        (self.to_object(&surface) - self.to_object(g)).norm() + self.at(s[0], s[1], s[2])
    }

    /// `(|sdf| < surface_thresh, sdf)` at a grid point.
    pub fn on_surface(&self, g: &GridPoint) -> (bool, f64) {
        let v = self.value(g);
        (v.abs() < self.surface_thresh, v)
    }

    /// Outward surface normal at a surface point, grid basis (dex-net `surface_normal`): the normal of
    /// a plane fitted to the on-surface samples of a 27-point star of radius 1.5 voxels, oriented so that
    /// stepping along it increases the distance. `None` when the point is not on the surface.
    pub fn surface_normal(&self, g: &GridPoint) -> Option<Vector3<f64>> {
        if self.value(g).abs() >= self.surface_thresh {
            return None;
        }
        let steps = [-NORMAL_RADIUS_GRID, 0.0, NORMAL_RADIUS_GRID];
        let mut samples: Vec<(Vector3<f64>, f64)> = Vec::with_capacity(27);
        for dx in steps {
            for dy in steps {
                for dz in steps {
                    let mut d = Vector3::new(dx, dy, dz);
                    if d != Vector3::zeros() {
                        d = NORMAL_RADIUS_GRID * d / d.norm();
                    }
                    let p = GridPoint(g.0 + d);
                    let v = self.value(&p);
                    if v.abs() < self.surface_thresh {
                        samples.push((p.0, v));
                    }
                }
            }
        }
        samples.sort_by(|a, b| a.1.total_cmp(&b.1));
        let mean = samples.iter().fold(Vector3::zeros(), |acc, s| acc + s.0) / samples.len() as f64;
        let scatter = samples.iter().fold(Matrix3::zeros(), |acc, s| {
            let a = s.0 - mean;
            acc + a * a.transpose()
        });
        let mut n = if scatter == Matrix3::zeros() {
            Vector3::z()
        } else {
            let eig = SymmetricEigen::new(scatter);
            let imin = eig.eigenvalues.imin();
            eig.eigenvectors.column(imin).into_owned()
        };
        if self.value(&GridPoint(g.0 + n * NORMAL_ORIENT_STEP_GRID)) < self.value(g) {
            n = -n;
        }
        Some(n)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Exact SDF of an axis-aligned box with half extents `h`, sampled on a grid with `margin` around it.
    pub fn box_sdf(h: Vector3<f64>, res: f64, margin: f64, noise: f64, seed: u64) -> Sdf {
        Sdf::cuboid(h, res, margin, noise, seed, OutOfGrid::AllSurface).unwrap()
    }

    #[test]
    fn trilinear_hits_grid_values_and_interpolates() {
        let sdf = box_sdf(Vector3::new(0.03, 0.02, 0.05), 0.0015, 0.01, 0.0, 1);
        let g = GridPoint(Vector3::new(5.0, 6.0, 7.0));
        assert!((sdf.value(&g) - sdf.at(5, 6, 7)).abs() < 1e-15);
        let mid = GridPoint(Vector3::new(5.5, 6.0, 7.0));
        assert!((sdf.value(&mid) - 0.5 * (sdf.at(5, 6, 7) + sdf.at(6, 6, 7))).abs() < 1e-15);
        // Upper face: clamped to the last voxel, missing corners count zero.
        let [nx, ny, nz] = sdf.dims();
        let top = GridPoint(Vector3::new(
            (nx - 1) as f64,
            (ny - 1) as f64,
            (nz - 1) as f64,
        ));
        assert!((sdf.value(&top) - sdf.at(nx - 1, ny - 1, nz - 1)).abs() < 1e-15);
    }

    #[test]
    fn frames_round_trip_and_grid_to_object_is_affine() {
        let sdf = box_sdf(Vector3::new(0.03, 0.02, 0.05), 0.0015, 0.03, 0.0, 1);
        let g = GridPoint(Vector3::new(10.0, 20.0, 30.0));
        let p = sdf.to_object(&g);
        let expect: Vector3<f64> = sdf.origin() + 0.0015 * Vector3::new(10.0, 20.0, 30.0);
        assert!((p.coords - expect).norm() < 1e-9);
        assert!((sdf.to_grid(&p).0 - g.0).norm() < 1e-4);
    }

    #[test]
    fn out_of_grid_lookup_adds_distance_to_surface() {
        let sdf = box_sdf(Vector3::new(0.03, 0.02, 0.05), 0.0015, 0.01, 0.0, 1);
        // 10 cm beyond the +x face: about 0.1 + the face distance.
        let p = Point3::new(0.13, 0.0, 0.0);
        let v = sdf.value(&sdf.to_grid(&p));
        assert!((v - 0.1).abs() < 0.002, "{v}");
    }

    #[test]
    fn out_of_grid_ties_go_to_the_first_pool_entry_as_a_scan() {
        let sdf = box_sdf(Vector3::new(0.03, 0.02, 0.05), 0.0015, 0.01, 1e-6, 5);
        let [nx, ny, nz] = sdf.dims();
        let scan = |g: &GridPoint| {
            let mut best = (f64::INFINITY, sdf.out_of_grid_pool[0]);
            for &s in &sdf.out_of_grid_pool {
                let d = (Vector3::new(s[0] as f64, s[1] as f64, s[2] as f64) - g.0).norm();
                if d < best.0 {
                    best = (d, s);
                }
            }
            let s = best.1;
            (sdf.to_object(&GridPoint(Vector3::new(
                s[0] as f64,
                s[1] as f64,
                s[2] as f64,
            ))) - sdf.to_object(g))
            .norm()
                + sdf.at(s[0], s[1], s[2])
        };
        // Grid-aligned queries outside every face, where many surface voxels are equally near.
        for g in [
            Vector3::new(-5.0, (ny / 2) as f64, (nz / 2) as f64),
            Vector3::new((nx / 2) as f64, (ny + 7) as f64, (nz / 2) as f64),
            Vector3::new((nx + 3) as f64, (ny + 3) as f64, -4.0),
        ] {
            let g = GridPoint(g);
            assert_eq!(sdf.value(&g), scan(&g), "{:?}", g.0);
        }
    }

    #[test]
    fn normals_point_outward_on_faces() {
        let sdf = box_sdf(Vector3::new(0.03, 0.02, 0.05), 0.0015, 0.01, 1e-6, 3);
        for (p, n) in [
            (Point3::new(0.03, 0.0, 0.0), Vector3::x()),
            (Point3::new(0.0, -0.02, 0.01), -Vector3::y()),
            (Point3::new(0.01, 0.0, 0.05), Vector3::z()),
        ] {
            let got = sdf.surface_normal(&sdf.to_grid(&p)).unwrap();
            assert!(got.dot(&n) > 0.999, "{p}: {got}");
        }
        assert!(sdf
            .surface_normal(&sdf.to_grid(&Point3::origin()))
            .is_none());
    }

    #[test]
    fn text_format_round_trips_and_errors_name_lines() {
        let sdf = box_sdf(Vector3::new(0.01, 0.01, 0.01), 0.002, 0.004, 0.0, 1);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.sdf");
        sdf.write_text(&path).unwrap();
        let back = Sdf::read_text(&path, OutOfGrid::AllSurface).unwrap();
        assert_eq!(back.dims(), sdf.dims());
        assert!(back
            .data
            .iter()
            .zip(&sdf.data)
            .all(|(a, b)| (a - b).abs() < 1e-9));
        let err = Sdf::parse_text("2 2 2\n0 0 0\n0.1\n1\nx\n", OutOfGrid::AllSurface).unwrap_err();
        assert!(err.contains("line 5"), "{err}");
        let err = Sdf::parse_text("2 2 2\n0 0 0\n0.1\n1\n", OutOfGrid::AllSurface).unwrap_err();
        assert!(err.contains("expected 8 values"), "{err}");
    }
}
