//! An exponential moving average of the parameters (Polyak averaging), validated and kept as the
//! run's best model instead of the raw parameters. At the default learning rate the raw parameters
//! swing between validations (AP0.4 37 → 7 → 37 on the default run, as the depth head flips bins);
//! their average over the last ~1/(1 − decay) steps does not. Training itself is unchanged: the
//! average only reads the parameters, so switching it on for a running job keeps its trajectory.

use candle_core::{Device, Result, Var};
use candle_nn::VarMap;

use crate::model::{GeometricBranch, GeometricConfig};
use crate::seeded::seeded_var_builder;

/// The default decay: the average spans the last ~1000 steps (1.3 epochs of the default run).
pub const DEFAULT_EMA_DECAY: f64 = 0.999;

/// The average's decay at its `t`-th update: `min(decay, (1 + t) / (10 + t))`, so that early
/// updates are not dominated by the parameters it started from (TensorFlow's `num_updates`).
pub fn effective_decay(decay: f64, t: usize) -> f64 {
    let t = t as f64;
    decay.min((1.0 + t) / (10.0 + t))
}

/// The averaged parameters, as a branch of their own.
pub struct ParamAverage {
    map: VarMap,
    net: GeometricBranch,
}

fn vars_by_name(map: &VarMap) -> Vec<(String, Var)> {
    let data = map.data().lock().unwrap_or_else(|p| p.into_inner());
    let mut v: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

impl ParamAverage {
    /// A branch of configuration `cfg` holding a copy of `params`.
    pub fn new(cfg: &GeometricConfig, params: &VarMap, device: &Device) -> Result<Self> {
        let map = VarMap::new();
        let net = GeometricBranch::load(seeded_var_builder(&map, 0, device), cfg)?;
        let avg = Self { map, net };
        avg.copy_from(params)?;
        Ok(avg)
    }

    /// Sets the average to `params`.
    pub fn copy_from(&self, params: &VarMap) -> Result<()> {
        self.blend(params, 0.0)
    }

    /// `average ← d · average + (1 − d) · params`.
    pub fn blend(&self, params: &VarMap, d: f64) -> Result<()> {
        let mine = vars_by_name(&self.map);
        let theirs = vars_by_name(params);
        if mine.len() != theirs.len() {
            candle_core::bail!(
                "average of {} parameters, model of {}",
                mine.len(),
                theirs.len()
            );
        }
        for ((name, a), (other, p)) in mine.iter().zip(&theirs) {
            if name != other {
                candle_core::bail!("average holds {name}, model {other}");
            }
            let p = p.as_detached_tensor();
            let next = if d == 0.0 {
                p
            } else {
                ((a.as_detached_tensor() * d)? + (p * (1.0 - d))?)?
            };
            a.set(&next)?;
        }
        Ok(())
    }

    /// The averaged branch.
    pub fn net(&self) -> &GeometricBranch {
        &self.net
    }

    /// Its parameters (what `best.safetensors` holds).
    pub fn map(&self) -> &VarMap {
        &self.map
    }

    /// Loads an average saved with `map().save(path)`.
    pub fn load(&mut self, path: &std::path::Path) -> Result<()> {
        self.map.load(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_average_moves_towards_the_parameters() {
        let device = Device::Cpu;
        let cfg = GeometricConfig::default();
        let params = VarMap::new();
        GeometricBranch::load(seeded_var_builder(&params, 1, &device), &cfg).unwrap();
        let avg = ParamAverage::new(&cfg, &params, &device).unwrap();
        let first = |m: &VarMap| -> f32 {
            vars_by_name(m)[0]
                .1
                .as_tensor()
                .flatten_all()
                .unwrap()
                .get(0)
                .unwrap()
                .to_scalar()
                .unwrap()
        };
        assert_eq!(first(avg.map()), first(&params), "starts as a copy");
        let before = first(&params);
        let (name, v) = vars_by_name(&params).remove(0);
        v.set(&(v.as_tensor() + 1.0).unwrap()).unwrap();
        avg.blend(&params, 0.75).unwrap();
        let got = first(avg.map());
        assert!(
            (got - (before + 0.25)).abs() < 1e-5,
            "{name}: {got} vs {before}"
        );
        assert_eq!(effective_decay(0.999, 0), 0.1);
        assert_eq!(effective_decay(0.999, 1_000_000), 0.999);
    }
}
