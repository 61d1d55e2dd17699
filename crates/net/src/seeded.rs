//! Seeded parameter initialisation. candle's CPU initialisers draw from the thread RNG and cannot be
//! seeded (`Device::Cpu.set_seed` bails), so two runs of the same configuration started apart; this
//! backend draws every new parameter from a ChaCha stream keyed by the run's seed and the parameter's
//! name, with candle's own distributions, so a seed fixes the initial model whatever the creation
//! order.

use candle_core::{DType, Device, Result, Shape, Tensor, Var};
use candle_nn::init::{FanInOut, NormalOrUniform};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};

/// A [`VarMap`] whose missing entries are created from a seed.
pub struct SeededVarMap {
    map: VarMap,
    seed: u64,
}

/// A var builder over `map` that creates missing parameters deterministically from `seed`.
pub fn seeded_var_builder(map: &VarMap, seed: u64, device: &Device) -> VarBuilder<'static> {
    VarBuilder::from_backend(
        Box::new(SeededVarMap {
            map: map.clone(),
            seed,
        }),
        DType::F32,
        device.clone(),
    )
}

/// FNV-1a of the name, mixed with the seed.
fn stream(seed: u64, name: &str) -> rand_chacha::ChaCha8Rng {
    let h = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ h)
}

fn draw(init: Init, shape: &Shape, rng: &mut impl Rng) -> Vec<f32> {
    let n = shape.elem_count();
    let uniform = |lo: f64, up: f64, rng: &mut dyn rand::RngCore| -> Vec<f32> {
        (0..n).map(|_| rng.random_range(lo..up) as f32).collect()
    };
    let normal = |mean: f64, std: f64, rng: &mut dyn rand::RngCore| -> Vec<f32> {
        // Box-Muller: one standard normal from two uniforms.
        (0..n)
            .map(|_| {
                let (u, v): (f64, f64) = (rng.random_range(f64::EPSILON..1.0), rng.random());
                let z = (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos();
                (mean + std * z) as f32
            })
            .collect()
    };
    match init {
        Init::Const(v) => vec![v as f32; n],
        Init::Uniform { lo, up } if lo < up => uniform(lo, up, rng),
        Init::Uniform { lo, .. } => vec![lo as f32; n],
        Init::Randn { mean, stdev } => normal(mean, stdev, rng),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let fan = match fan {
                FanInOut::FanIn => FanInOut::FanIn.for_shape(shape),
                FanInOut::FanOut => FanInOut::FanOut.for_shape(shape),
            };
            let std = non_linearity.gain() / (fan.max(1) as f64).sqrt();
            match dist {
                NormalOrUniform::Uniform => {
                    let b = 3f64.sqrt() * std;
                    uniform(-b, b, rng)
                }
                NormalOrUniform::Normal => normal(0.0, std, rng),
            }
        }
    }
}

impl SimpleBackend for SeededVarMap {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let mut data = self.map.data().lock().expect("var map lock");
        if let Some(v) = data.get(name) {
            if v.shape() != &s {
                candle_core::bail!("shape mismatch on {name}: {s:?} <> {:?}", v.shape());
            }
            return Ok(v.as_tensor().clone());
        }
        let values = draw(h, &s, &mut stream(self.seed, name));
        let var = Var::from_tensor(&Tensor::from_vec(values, s, dev)?.to_dtype(dtype)?)?;
        let t = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(t)
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        candle_core::bail!("{name}: a seeded var map creates parameters only with a shape")
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.map
            .data()
            .lock()
            .expect("var map lock")
            .contains_key(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_nn::linear;

    fn weights(seed: u64) -> Vec<Vec<f32>> {
        let map = VarMap::new();
        let vb = seeded_var_builder(&map, seed, &Device::Cpu);
        let l = linear(4, 3, vb.pp("a")).unwrap();
        l.weight().to_vec2().unwrap()
    }

    #[test]
    fn same_seed_same_parameters_other_seed_other_ones() {
        assert_eq!(weights(1), weights(1));
        assert_ne!(weights(1), weights(2));
        // candle's default for a linear weight: Kaiming normal, std = sqrt(2 / fan_in)... bounded here.
        assert!(weights(3).iter().flatten().all(|w| w.abs() < 5.0));
    }
}
