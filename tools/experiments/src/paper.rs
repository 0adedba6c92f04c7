//! The paper's experiments as `apprentice demo` sets them up: the KB learned from generated
//! reaching demos, and each task learned from one generated task demo.

use crate::generator::{
    entry_specs, generate_entry_demos, generate_task_demo, NoiseModel, PaperTask,
};
use crate::ExperimentError;
use apprentice_contract::{LearnConfig, TaskModel};

/// The KB and the task models as `apprentice demo` builds them: 7 generated reaching demos per
/// entry (six entries), each entry learned, then each task learned from one generated demo.
pub fn learn_paper_tasks(
    tasks: &[PaperTask],
    seed: u64,
    cfg: &LearnConfig,
) -> Result<Vec<TaskModel>, ExperimentError> {
    let noise = NoiseModel::default();
    let mut rng = apprentice_kb::seeded_rng(seed);
    let mut kb = Vec::new();
    for spec in entry_specs() {
        let demos = generate_entry_demos(&spec, 7, &noise, &mut rng, 0);
        kb.push(apprentice_kb::learn_entry(&demos, cfg, &mut rng)?);
    }
    tasks
        .iter()
        .map(|&t| {
            // One stream per task: a task's model is the same whether it is learned alone
            // (`--task 2`) or with the others (`--task all`), so any trial can be rerun alone.
            let index = PaperTask::ALL.iter().position(|&x| x == t).unwrap_or(0) as u64;
            let mut rng = apprentice_kb::seeded_rng(1000 + seed + 7919 * index);
            let demo = generate_task_demo(t, 0, &noise, &mut rng, 0)?;
            Ok(apprentice_kb::learn_task(
                &demo,
                &kb,
                cfg,
                &apprentice_kb::TaskConfig::default(),
            )?)
        })
        .collect()
}
