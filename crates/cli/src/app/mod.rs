//! What only the binary's commands use (not library API): the evaluator's speed table, learning-curve
//! plots, scene lists, the simulation runner and the Stage-2 training run.

pub mod eval_bench;
pub mod grounding;
pub mod plot;
pub mod scene_list;
pub mod sim_mmgrasp;
pub mod simulate;
pub mod stage2;
