//! Adam (Kingma & Ba 2015; the seed paper's optimiser) with its moments kept by parameter name, so
//! that a training run can be stopped at any step and resumed bit for bit. candle-nn's `AdamW`
//! keeps its moments private (no way to save them), which is why this small optimiser exists.
//!
//! The update is candle-nn's `AdamW` with zero weight decay, operation for operation:
//! `m ← β1 m + (1 − β1) g`, `v ← β2 v + (1 − β2) g²`, `θ ← θ − lr · m̂ / (√v̂ + ε)` with the
//! bias-corrected `m̂ = m / (1 − β1^t)`, `v̂ = v / (1 − β2^t)`.

use std::collections::HashMap;
use std::path::Path;

use candle_core::backprop::GradStore;
use candle_core::{Device, Result, Tensor, Var};
use candle_nn::VarMap;

/// β1, β2 and ε (Kingma & Ba's defaults, candle's too).
const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

/// One parameter with its moments.
#[derive(Debug)]
struct Slot {
    name: String,
    param: Var,
    m: Var,
    v: Var,
}

/// Adam over every parameter of a [`VarMap`], in name order.
#[derive(Debug)]
pub struct Adam {
    slots: Vec<Slot>,
    steps: usize,
    lr: f64,
}

impl Adam {
    /// Adam over `map`'s parameters with learning rate `lr`, moments zero.
    pub fn new(map: &VarMap, lr: f64) -> Result<Self> {
        Self::new_filtered(map, lr, |_| true)
    }

    /// Adam over the parameters of `map` whose names pass `trains`; the others never change.
    pub fn new_filtered(map: &VarMap, lr: f64, trains: impl Fn(&str) -> bool) -> Result<Self> {
        let mut named: Vec<(String, Var)> = map
            .data()
            .lock()
            .expect("var map poisoned")
            .iter()
            .filter(|(n, v)| v.dtype().is_float() && trains(n))
            .map(|(n, v)| (n.clone(), v.clone()))
            .collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let slots = named
            .into_iter()
            .map(|(name, param)| {
                let (shape, dtype, dev) = (param.shape().clone(), param.dtype(), param.device());
                Ok(Slot {
                    m: Var::zeros(&shape, dtype, dev)?,
                    v: Var::zeros(&shape, dtype, dev)?,
                    name,
                    param,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            slots,
            steps: 0,
            lr,
        })
    }

    /// Steps taken so far (t of the bias correction).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Sets the learning rate of the next steps.
    pub fn set_learning_rate(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// The learning rate.
    pub fn learning_rate(&self) -> f64 {
        self.lr
    }

    /// Back-propagates `loss` and takes one step.
    pub fn backward_step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        self.step(&grads)
    }

    /// One step with `grads`; parameters without a gradient keep their value and moments.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.steps += 1;
        let t = self.steps as i32;
        let scale_m = 1.0 / (1.0 - BETA1.powi(t));
        let scale_v = 1.0 / (1.0 - BETA2.powi(t));
        for s in &self.slots {
            let Some(g) = grads.get(&s.param) else {
                continue;
            };
            let next_m = ((s.m.as_tensor() * BETA1)? + (g * (1.0 - BETA1))?)?;
            let next_v = ((s.v.as_tensor() * BETA2)? + (g.sqr()? * (1.0 - BETA2))?)?;
            let m_hat = (&next_m * scale_m)?;
            let v_hat = (&next_v * scale_v)?;
            let update = (m_hat / (v_hat.sqrt()? + EPS)?)?;
            let next = (s.param.as_tensor() - (update * self.lr)?)?;
            s.m.set(&next_m)?;
            s.v.set(&next_v)?;
            s.param.set(&next)?;
        }
        Ok(())
    }

    /// Writes the moments (`m.NAME`, `v.NAME`) to a safetensors file; the step count is the caller's
    /// to keep (it goes into the training state).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut tensors = HashMap::new();
        for s in &self.slots {
            tensors.insert(format!("m.{}", s.name), s.m.as_tensor().clone());
            tensors.insert(format!("v.{}", s.name), s.v.as_tensor().clone());
        }
        candle_core::safetensors::save(&tensors, path)
    }

    /// Reads moments written by [`Self::save`] and sets the step count to `steps`. Every parameter
    /// must have both moments, of its shape.
    pub fn load(&mut self, path: &Path, steps: usize, device: &Device) -> Result<()> {
        let tensors = candle_core::safetensors::load(path, device)?;
        for s in &self.slots {
            for (kind, var) in [("m", &s.m), ("v", &s.v)] {
                let key = format!("{kind}.{}", s.name);
                let t = tensors.get(&key).ok_or_else(|| {
                    candle_core::Error::Msg(format!("{}: no {key}", path.display()))
                })?;
                if t.shape() != var.shape() {
                    candle_core::bail!(
                        "{}: {key} has shape {:?}, the parameter {:?}",
                        path.display(),
                        t.shape(),
                        var.shape()
                    );
                }
                var.set(t)?;
            }
        }
        self.steps = steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::DType;
    use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder};

    fn quadratic(map: &VarMap) -> Tensor {
        let w = map.data().lock().unwrap()["w"].as_tensor().clone();
        let target = Tensor::new(&[1f32, -2.0, 0.5], &Device::Cpu).unwrap();
        (w - target).unwrap().sqr().unwrap().sum_all().unwrap()
    }

    fn map_with_w(init: [f32; 3]) -> VarMap {
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu);
        vb.get_with_hints(3, "w", candle_nn::Init::Const(0.0))
            .unwrap();
        map.data()
            .lock()
            .unwrap()
            .get("w")
            .unwrap()
            .set(&Tensor::new(&init, &Device::Cpu).unwrap())
            .unwrap();
        map
    }

    #[test]
    fn same_steps_as_candle_adamw_without_decay() {
        let (a, b) = (map_with_w([0.3, 0.1, -0.7]), map_with_w([0.3, 0.1, -0.7]));
        let mut ours = Adam::new(&a, 1e-2).unwrap();
        let mut theirs = AdamW::new(
            b.all_vars(),
            ParamsAdamW {
                lr: 1e-2,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        for _ in 0..20 {
            ours.backward_step(&quadratic(&a)).unwrap();
            theirs.backward_step(&quadratic(&b)).unwrap();
        }
        let (x, y): (Vec<f32>, Vec<f32>) = (
            a.data().lock().unwrap()["w"].to_vec1().unwrap(),
            b.data().lock().unwrap()["w"].to_vec1().unwrap(),
        );
        assert_eq!(x, y);
        assert_eq!(ours.steps(), 20);
    }

    #[test]
    fn saved_and_loaded_state_continues_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let straight = map_with_w([0.3, 0.1, -0.7]);
        let mut opt = Adam::new(&straight, 1e-2).unwrap();
        for _ in 0..10 {
            opt.backward_step(&quadratic(&straight)).unwrap();
        }
        // Stop after 4 steps, save, rebuild everything, resume.
        let first = map_with_w([0.3, 0.1, -0.7]);
        let mut opt1 = Adam::new(&first, 1e-2).unwrap();
        for _ in 0..4 {
            opt1.backward_step(&quadratic(&first)).unwrap();
        }
        opt1.save(&dir.path().join("adam.safetensors")).unwrap();
        first.save(dir.path().join("model.safetensors")).unwrap();
        let mut resumed = map_with_w([0.0, 0.0, 0.0]);
        resumed.load(dir.path().join("model.safetensors")).unwrap();
        let mut opt2 = Adam::new(&resumed, 1e-2).unwrap();
        opt2.load(&dir.path().join("adam.safetensors"), 4, &Device::Cpu)
            .unwrap();
        for _ in 0..6 {
            opt2.backward_step(&quadratic(&resumed)).unwrap();
        }
        let (x, y): (Vec<f32>, Vec<f32>) = (
            straight.data().lock().unwrap()["w"].to_vec1().unwrap(),
            resumed.data().lock().unwrap()["w"].to_vec1().unwrap(),
        );
        assert_eq!(x, y);
    }
}
