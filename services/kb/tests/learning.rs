//! Scores the learner against the generator's ground truth.

use apprentice_kb::generator::{
    entry_specs, generate_entry_demos, generate_task_demo, score_entry, score_task, NoiseModel,
    PaperTask,
};
use apprentice_kb::task::TaskConfig;
use apprentice_kb::{learn_entry, learn_task, KbEntry, LearnConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn learn_all(seed: u64, n: usize, cfg: &LearnConfig) -> Vec<KbEntry> {
    let noise = NoiseModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    entry_specs()
        .iter()
        .map(|spec| {
            let demos = generate_entry_demos(spec, n, &noise, &mut rng, 0);
            learn_entry(&demos, cfg, &mut rng).unwrap()
        })
        .collect()
}

#[test]
fn sweep_report() {
    let cfg = LearnConfig::default();
    let specs = entry_specs();
    let mut perfect = 0;
    let mut total = 0;
    let (mut dims_in, mut dims, mut ratio, mut free) = (0, 0, 0.0, 0);
    let mut task_ok = 0;
    let mut task_total = 0;
    for seed in 0..30 {
        let kb = learn_all(seed, 7, &cfg);
        for (e, s) in kb.iter().zip(&specs) {
            let sc = score_entry(e, s);
            total += 1;
            dims_in += sc.region_dims_contained;
            dims += sc.region_dims_total;
            ratio += sc.free_width_ratio_sum;
            free += sc.free_dims;
            if sc.structure_ok() {
                perfect += 1;
            } else {
                println!("seed {seed} {}: {:?}", sc.entry, sc.problems);
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        for task in PaperTask::ALL {
            let demo = generate_task_demo(task, 0, &NoiseModel::default(), &mut rng, 0).unwrap();
            let model = learn_task(&demo, &kb, &cfg, &TaskConfig::default()).unwrap();
            let sc = score_task(&model, &task.truth());
            task_total += 1;
            if sc.matches_ok && sc.lines_ok {
                task_ok += 1;
            } else {
                println!("seed {seed} {}: {:?}", sc.task, sc.problems);
            }
        }
    }
    println!("entries structure ok {perfect}/{total}, tasks {task_ok}/{task_total}, dims contained {dims_in}/{dims}, free width ratio {:.2}", ratio / free as f64);
}
