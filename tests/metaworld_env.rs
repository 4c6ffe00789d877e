//! The Meta-World port as an `Env`: rendering (seeded renders repeat, the object shows, the
//! hidden goal does not), the experts on idx's own seeded episodes, and clear errors for bad
//! input. `make frames` writes the example frames of docs/frames/ (examples/frames.rs).

use idx::envs::metaworld::{example_frame, tasks, MetaWorld, Pixels, StateKeys};
use idx::envs::{Env, RenderSettings};
use idx::seeded::SplitMix64;
use std::path::Path;

fn pixels(hide_goal: bool) -> Option<Pixels> {
    Some(Pixels {
        settings: RenderSettings::fast(),
        image_size: 120,
        hide_goal,
    })
}

fn frame(env: &mut MetaWorld, layout: &[f64]) -> Vec<u8> {
    env.reset_to(layout, env.spec().hand_init).unwrap();
    env.observe().unwrap().pixels
}

fn differing(a: &[u8], b: &[u8]) -> usize {
    a.iter().zip(b).filter(|(x, y)| x != y).count()
}

#[test]
fn renders_repeat_and_show_the_object_but_not_the_hidden_goal() {
    let mut env = MetaWorld::new("pick-place", pixels(true), StateKeys::PositionObject).unwrap();
    let base = [0.0, 0.65, 0.02, -0.05, 0.85, 0.2];
    let first = frame(&mut env, &base);
    assert_eq!(first.len(), 120 * 120 * 3);
    let mut other = MetaWorld::new("pick-place", pixels(true), StateKeys::PositionObject).unwrap();
    assert_eq!(
        first,
        frame(&mut other, &base),
        "a seeded render must repeat exactly"
    );

    let moved_object = [0.08, 0.62, 0.02, -0.05, 0.85, 0.2];
    assert!(
        differing(&first, &frame(&mut env, &moved_object)) > 50,
        "moving the puck must change the image"
    );
    let moved_goal = [0.0, 0.65, 0.02, 0.08, 0.88, 0.1];
    assert_eq!(
        differing(&first, &frame(&mut env, &moved_goal)),
        0,
        "moving only the hidden goal must not change the image"
    );
    // The same move shows when the goal is visible, so the check above can fail.
    let mut visible =
        MetaWorld::new("pick-place", pixels(false), StateKeys::PositionObject).unwrap();
    let a = frame(&mut visible, &base);
    assert!(differing(&a, &frame(&mut visible, &moved_goal)) > 20);
}

#[test]
fn experts_solve_seeded_episodes() {
    // Door-open's scripted policy succeeds in about 75% of episodes in metaworld too (docs/metaworld.md).
    for (task, at_least) in [
        ("pick-place", 9),
        ("door-close", 9),
        ("door-lock", 9),
        ("door-unlock", 9),
        ("door-open", 5),
    ] {
        let mut env = MetaWorld::new(task, None, StateKeys::PositionGoalObject).unwrap();
        let mut successes = 0;
        for i in 0..10 {
            let layout = env.draw_layout(&mut SplitMix64::new(i));
            env.reset(100 + i, &layout).unwrap();
            successes += usize::from(env.run_expert().unwrap());
        }
        assert!(
            successes >= at_least,
            "{task}: the expert solved {successes}/10"
        );
    }
}

#[test]
fn bad_input_gets_a_clear_error() {
    let unknown = MetaWorld::new("pick-plaice", None, StateKeys::PositionObject)
        .err()
        .unwrap();
    let message = format!("{unknown:#}");
    assert!(
        message.contains("pick-plaice") && message.contains("pick-place"),
        "{message}"
    );

    let mut env = MetaWorld::new("pick-place", None, StateKeys::PositionObject).unwrap();
    let layout = env.draw_layout(&mut SplitMix64::new(0));
    env.reset(0, &layout).unwrap();
    let short = env.step(&[0.0, 0.0, 0.0]).unwrap_err();
    assert!(format!("{short}").contains("4 finite numbers"), "{short}");
    let nan = env.step(&[0.0, f32::NAN, 0.0, 0.0]).unwrap_err();
    assert!(format!("{nan}").contains("4 finite numbers"), "{nan}");
    let outside = env.reset(0, &[5.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap_err();
    assert!(format!("{outside}").contains("layout within"), "{outside}");
    // The env is still usable after refusing bad input.
    env.step(&[0.1, 0.0, 0.0, 1.0]).unwrap();
}

fn frames_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/frames")
}

/// The default rendering path draws every task's example frame exactly as committed: reading
/// back only the kept window changes no pixel of the full-frame render it was cropped from.
#[test]
fn every_example_frame_is_drawn_exactly() {
    for task in tasks() {
        let file = std::fs::File::open(frames_dir().join(format!("{task}.png"))).unwrap();
        let mut reader = png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut expected = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut expected).unwrap();
        assert_eq!(
            (info.width, info.height, info.color_type),
            (120, 120, png::ColorType::Rgb),
            "{task}.png"
        );
        let drawn = example_frame(task).unwrap();
        assert_eq!(
            differing(&drawn, &expected[..info.buffer_size()]),
            0,
            "{task}: the frame differs from docs/frames/{task}.png"
        );
    }
}

#[test]
fn the_door_split_mixes_tasks_by_context() {
    use idx::envs::metaworld::{MultiTask, DOOR_TASKS};
    let mut env = MultiTask::new(DOOR_TASKS, None, StateKeys::PositionGoalObject).unwrap();
    for (index, task) in DOOR_TASKS.iter().enumerate() {
        let context = MultiTask::context(DOOR_TASKS, index, &mut SplitMix64::new(1));
        env.reset(5, &context).unwrap();
        assert_eq!(env.state().len(), 21);
        let mut solved = false;
        for _ in 0..env.max_steps() {
            solved |= env.success();
            let action = env.expert_action();
            env.step(&action).unwrap();
        }
        assert!(solved, "{task}: the expert failed");
    }
    let wrong = env.reset(5, &[7.0, 0.0, 0.9, 0.15]).unwrap_err();
    assert!(format!("{wrong}").contains("task index"), "{wrong}");
}

#[test]
fn the_ml45_and_r3m_splits_follow_the_reference() {
    use idx::envs::metaworld::{spec, MultiTask, Split, ENV_LIST, R3M_FINETUNE_TASKS};
    use std::collections::BTreeSet;
    let unique: BTreeSet<&str> = ENV_LIST.iter().copied().collect();
    assert_eq!((ENV_LIST.len(), unique.len()), (53, 50));
    assert_eq!(
        unique,
        tasks().collect(),
        "ENV_LIST names every ported task"
    );
    for (a, b) in [(28, 39), (33, 45), (31, 47)] {
        assert_eq!(
            ENV_LIST[a], ENV_LIST[b],
            "docs/reference.md §1.2's duplicates"
        );
    }
    let name = |i: &usize| ENV_LIST[*i];
    let ml45 = Split::ml45();
    let r3m = Split::r3m();
    assert_eq!(
        ml45.finetune.map(|i| ENV_LIST[i]),
        [
            "bin-picking",
            "box-close",
            "hand-insert",
            "door-lock",
            "door-unlock"
        ]
    );
    assert_eq!(r3m.finetune.map(|i| ENV_LIST[i]), R3M_FINETUNE_TASKS);
    for split in [&ml45, &r3m] {
        let pretrain: BTreeSet<&str> = split.pretrain.iter().map(name).collect();
        assert_eq!((split.pretrain.len(), pretrain.len()), (48, 45));
        assert!(split
            .finetune
            .iter()
            .all(|i| !pretrain.contains(ENV_LIST[*i])));
        // Contexts name an entry of the split's own list and a layout that task accepts.
        for task_id in 0..20 {
            let context = split.pretrain_context(task_id);
            let entry = context[0] as usize;
            assert!(split.pretrain.contains(&entry));
            assert!((spec(ENV_LIST[entry]).unwrap().accept)(&context[1..]));
        }
    }
    // In distribution (the reference's `all`), pretraining covers all 53 entries.
    let all = Split::ml45().with_finetune_tasks_in_pretraining();
    assert_eq!(all.pretrain, (0..53).collect::<Vec<_>>());
    // A finetuning context runs in the multi-task env, and its expert solves it.
    let mut env = MultiTask::new(&ENV_LIST, None, StateKeys::PositionGoalObject).unwrap();
    // The env keeps only a few tasks built; a rebuilt one resets exactly as before.
    let first = ml45.pretrain_context(0);
    env.reset(9, &first).unwrap();
    let before = env.state();
    let others: BTreeSet<usize> = (1..8)
        .map(|task_id| ml45.pretrain_context(task_id)[0] as usize)
        .filter(|&entry| entry != first[0] as usize)
        .collect();
    assert!(others.len() >= 4, "enough other tasks to evict the first");
    for task_id in 1..8 {
        env.reset(9, &ml45.pretrain_context(task_id)).unwrap();
    }
    env.reset(9, &first).unwrap();
    assert_eq!(env.state(), before, "a rebuilt task resets differently");
    let context = r3m.finetune_context(4, 7);
    assert_eq!(ENV_LIST[context[0] as usize], "hammer");
    env.reset(3, &context).unwrap();
    let mut solved = false;
    for _ in 0..env.max_steps() {
        solved |= env.success();
        let action = env.expert_action();
        env.step(&action).unwrap();
    }
    assert!(solved, "hammer's expert failed");
}

/// Worker threads take Mesa's EGL displays in turn (the device platform's software device, then
/// the surfaceless platform, when both render with llvmpipe): a frame must not depend on which
/// display drew it.
#[test]
fn every_egl_display_draws_the_same_frames() {
    let (displays, renderer) = idx::envs::egl::display_count().unwrap();
    let layout = [0.05, 0.7, 0.02, -0.05, 0.85, 0.2];
    let mut frames: Vec<Option<Vec<u8>>> = vec![None; displays];
    for _ in 0..20 {
        if frames.iter().all(Option::is_some) {
            break;
        }
        let (display, frame) = std::thread::spawn(move || {
            let mut env =
                MetaWorld::new("pick-place", pixels(false), StateKeys::PositionObject).unwrap();
            let display = idx::envs::egl::thread_display().unwrap();
            (display, frame(&mut env, &layout))
        })
        .join()
        .unwrap();
        frames[display] = Some(frame);
    }
    let frames: Vec<Vec<u8>> = frames.into_iter().map(|f| f.unwrap()).collect();
    eprintln!("{displays} EGL display(s), {renderer}");
    assert!(
        frames[0].iter().any(|&v| v != frames[0][0]),
        "a blank frame"
    );
    for (display, frame) in frames.iter().enumerate().skip(1) {
        assert_eq!(
            differing(&frames[0], frame),
            0,
            "display {display} drew another frame than display 0"
        );
    }
}
