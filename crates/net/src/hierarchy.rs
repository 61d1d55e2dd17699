//! The point hierarchy of the encoder, computed once per cloud on the CPU: per level the points, their
//! k nearest neighbours, how each level is sampled from the finer one (farthest point sampling and a
//! k-NN pooling neighbourhood) and how features flow back up (3-NN inverse-distance interpolation).

use candle_core::{Device, Result, Tensor};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use mmgrasp_geometry::sampling::farthest_point_sampling;
use mmgrasp_geometry::Point3;
use rayon::prelude::*;

/// Neighbours used to interpolate a coarse level's features onto a finer one.
pub const UP_NEIGHBOURS: usize = 3;

/// One level of the hierarchy (level 0 is the input cloud).
#[derive(Debug, Clone)]
pub struct Level {
    /// Coordinates `[N_l, 3]`.
    pub pos: Tensor,
    /// Attention neighbourhoods within the level `[N_l, K]` (u32).
    pub knn: Tensor,
    /// For levels > 0: neighbours in the finer level pooled into each point `[N_l, K]` (u32).
    pub pool: Option<Tensor>,
    /// For levels < last: the 3 nearest coarser points of each point `[N_l, 3]` (u32) and their
    /// normalised inverse-distance weights `[N_l, 3, 1]`.
    pub up: Option<(Tensor, Tensor)>,
}

/// All levels of a cloud.
#[derive(Debug, Clone)]
pub struct Hierarchy {
    /// Finest first.
    pub levels: Vec<Level>,
}

fn tree(points: &[Point3<f64>]) -> ImmutableKdTree<f64, 3> {
    let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    ImmutableKdTree::new_from_slice(&coords)
}

fn knn(
    tree: &ImmutableKdTree<f64, 3>,
    queries: &[Point3<f64>],
    k: usize,
    available: usize,
    device: &Device,
) -> Result<Tensor> {
    let k = k.min(available).max(1);
    let nz = std::num::NonZero::new(k).expect("k >= 1");
    // Queries are independent: in parallel, collected in query order.
    let idx: Vec<u32> = queries
        .par_iter()
        .flat_map_iter(|q| {
            tree.nearest_n::<SquaredEuclidean>(&[q.x, q.y, q.z], nz)
                .into_iter()
                .map(|n| n.item as u32)
        })
        .collect();
    Tensor::from_vec(idx, (queries.len(), k), device)
}

/// Coordinates enter the network in centimetres: in metres, neighbour offsets (~5 mm) are so small
/// that Δ's MLP and the stem output little more than their biases, and the features carry no shape.
pub const NET_UNITS_PER_M: f64 = 100.0;

fn pos_tensor(points: &[Point3<f64>], device: &Device) -> Result<Tensor> {
    let s = NET_UNITS_PER_M;
    let v: Vec<f32> = points
        .iter()
        .flat_map(|p| [(p.x * s) as f32, (p.y * s) as f32, (p.z * s) as f32])
        .collect();
    Tensor::from_vec(v, (points.len(), 3), device)
}

impl Hierarchy {
    /// Builds `strides.len() + 1` levels: level l+1 keeps every `strides[l]`-th point by FPS.
    pub fn build(
        points: &[Point3<f64>],
        strides: &[usize],
        k: usize,
        device: &Device,
    ) -> Result<Self> {
        let mut clouds = vec![points.to_vec()];
        let mut samples = Vec::new();
        for &s in strides {
            let prev = clouds.last().expect("non-empty");
            let idx = farthest_point_sampling(prev, (prev.len() / s).max(1), 0.0);
            clouds.push(idx.iter().map(|&i| prev[i]).collect());
            samples.push(idx);
        }
        let trees: Vec<_> = clouds.iter().map(|c| tree(c)).collect();
        let mut levels = Vec::with_capacity(clouds.len());
        for (l, cloud) in clouds.iter().enumerate() {
            let pool = if l > 0 {
                Some(knn(&trees[l - 1], cloud, k, clouds[l - 1].len(), device)?)
            } else {
                None
            };
            let up = if l + 1 < clouds.len() {
                let coarse = &clouds[l + 1];
                let kk = UP_NEIGHBOURS.min(coarse.len());
                let nz = std::num::NonZero::new(kk).expect("coarse level non-empty");
                let (idx, w): (Vec<u32>, Vec<f32>) = cloud
                    .par_iter()
                    .flat_map_iter(|q| {
                        let nn = trees[l + 1].nearest_n::<SquaredEuclidean>(&[q.x, q.y, q.z], nz);
                        let inv: Vec<f64> = nn
                            .iter()
                            .map(|n| 1.0 / (n.distance.sqrt() + 1e-8))
                            .collect();
                        let s: f64 = inv.iter().sum();
                        nn.into_iter()
                            .zip(inv)
                            .map(move |(n, iw)| (n.item as u32, (iw / s) as f32))
                    })
                    .unzip();
                Some((
                    Tensor::from_vec(idx, (cloud.len(), kk), device)?,
                    Tensor::from_vec(w, (cloud.len(), kk, 1), device)?,
                ))
            } else {
                None
            };
            levels.push(Level {
                pos: pos_tensor(cloud, device)?,
                knn: knn(&trees[l], cloud, k, cloud.len(), device)?,
                pool,
                up,
            });
        }
        Ok(Self { levels })
    }
}
