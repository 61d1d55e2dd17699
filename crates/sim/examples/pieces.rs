//! Quality of the physics decomposition per library object: the share of points inside the solid
//! that some piece covers, and of points just outside that a piece wrongly covers.
use mmgrasp_sim::shapes::physics_pieces;
use mmgrasp_synth::objects::{LibraryConfig, ObjectLibrary};
use rand::{Rng, SeedableRng};
use rapier3d::prelude::*;

fn main() {
    let lib = ObjectLibrary::generate(&LibraryConfig::default(), 0);
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(30);
    for (i, info) in lib.objects.iter().enumerate().take(n) {
        let o = info.object().unwrap();
        let t = std::time::Instant::now();
        let pieces = physics_pieces(info.id, &o);
        let dt = t.elapsed().as_secs_f64();
        let hulls: Vec<SharedShape> = pieces
            .iter()
            .filter_map(|p| {
                let v: Vec<Vector> = p
                    .iter()
                    .map(|q| Vector::new(q.x as f32, q.y as f32, q.z as f32))
                    .collect();
                SharedShape::convex_hull(&v)
            })
            .collect();
        let (lo, hi) = o.bounds();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (mut inside, mut covered, mut outside, mut wrong) = (0, 0, 0, 0);
        for _ in 0..20000 {
            let p = nalgebra::Point3::new(
                rng.random_range(lo.x - 0.01..hi.x + 0.01),
                rng.random_range(lo.y - 0.01..hi.y + 0.01),
                rng.random_range(lo.z - 0.01..hi.z + 0.01),
            );
            let d = o.sdf(&p);
            let c = hulls.iter().any(|h| {
                h.contains_point(
                    &Pose::IDENTITY,
                    Vector::new(p.x as f32, p.y as f32, p.z as f32),
                )
            });
            if d < -0.002 {
                inside += 1;
                covered += usize::from(c);
            } else if d > 0.002 {
                outside += 1;
                wrong += usize::from(c);
            }
        }
        println!(
            "{i:3} {:?}: {} pieces in {dt:.2} s; inside covered {:.1} %, outside covered {:.1} %",
            info.category,
            pieces.len(),
            100.0 * covered as f64 / inside.max(1) as f64,
            100.0 * wrong as f64 / outside.max(1) as f64
        );
    }
}
