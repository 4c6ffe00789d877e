//! Every reader of outside bytes, fuzzed: seeded mutations of real files idx writes, read as idx
//! reads them (src/fuzz). Each input must be accepted or refused with an error naming the file:
//! no panic, no hang, no allocation beyond what the input backs. `make fuzz READER=… SECONDS=…`
//! runs one reader for longer with a fresh seed.

use idx::fuzz::{self, allocator::Counting, Budget};
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// The allocation peak and the panic hook are the process's: one test at a time uses them.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn alone() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// Inputs per reader in `make test`; the flax import reads a 7 MB tree per input.
fn inputs(reader: &str) -> usize {
    match reader {
        "flax-checkpoint" => 100,
        "config" | "sweep" | "override" => 1000,
        _ => 1500,
    }
}

#[test]
fn every_reader_of_outside_bytes_meets_the_rules() {
    let _alone = alone();
    // Panics are the failures counted: their messages are kept in the tally, not printed.
    std::panic::set_hook(Box::new(|_| {}));
    let chosen = std::env::var("IDX_FUZZ_READER").ok();
    let seconds: Option<u64> = std::env::var("IDX_FUZZ_SECONDS").ok().map(|s| {
        s.parse()
            .expect("IDX_FUZZ_SECONDS: a whole number of seconds")
    });
    let seed: u64 =
        std::env::var("IDX_FUZZ_SEED").map_or(1, |s| s.parse().expect("IDX_FUZZ_SEED: a number"));
    let work = tempfile::tempdir().unwrap();
    let failures = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures");
    let targets = fuzz::targets::all();
    if let Some(name) = &chosen {
        assert!(
            targets.iter().any(|t| t.name == name),
            "IDX_FUZZ_READER={name}: the readers are {}",
            targets
                .iter()
                .map(|t| t.name)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let mut rows = Vec::new();
    for target in &targets {
        if chosen.as_deref().is_some_and(|name| name != target.name) {
            continue;
        }
        let budget = match seconds {
            Some(s) => Budget::Time(Duration::from_secs(s)),
            None => Budget::Inputs(inputs(target.name)),
        };
        let start = std::time::Instant::now();
        let tally = match fuzz::campaign(target, work.path(), budget, seed, &failures) {
            Ok(tally) => tally,
            Err(e) => {
                let _ = std::panic::take_hook();
                panic!("{}: {e:#}", target.name)
            }
        };
        eprintln!(
            "{}: {} inputs in {:.1} s",
            target.name,
            tally.inputs,
            start.elapsed().as_secs_f64()
        );
        rows.push((target, tally));
    }
    let _ = std::panic::take_hook();
    println!("{}", fuzz::table(&rows));
    let broken: Vec<String> = (rows.iter())
        .flat_map(|(t, tally)| {
            (tally.failures.iter().take(3)).map(move |(path, outcome)| {
                format!("{}: {} -> {outcome:?}", t.name, path.display())
            })
        })
        .collect();
    assert!(
        broken.is_empty(),
        "inputs that broke a rule:\n{}",
        broken.join("\n")
    );
}

/// Reads `input` as `reader` does, in a freshly seeded case.
fn outcome_of(reader: &str, input: &[u8]) -> fuzz::Outcome {
    let targets = fuzz::targets::all();
    let target = targets.iter().find(|t| t.name == reader).expect("a reader");
    let case = tempfile::tempdir().unwrap();
    (target.seeds)(case.path()).unwrap();
    fuzz::try_input(target, case.path(), input).unwrap()
}

fn seed_of(reader: &str) -> Vec<u8> {
    let targets = fuzz::targets::all();
    let target = targets.iter().find(|t| t.name == reader).expect("a reader");
    let case = tempfile::tempdir().unwrap();
    (target.seeds)(case.path()).unwrap().remove(0)
}

#[test]
fn inputs_the_fuzzers_found_stay_refused() {
    let _alone = alone();
    // tests/fuzz_regressions/<reader>/<input>: inputs that once panicked or were refused without
    // naming the file.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions");
    let mut checked = 0;
    for reader in std::fs::read_dir(&root).unwrap() {
        let reader = reader.unwrap().path();
        let name = reader.file_name().unwrap().to_string_lossy().into_owned();
        for input in std::fs::read_dir(&reader).unwrap() {
            let input = input.unwrap().path();
            let outcome = outcome_of(&name, &std::fs::read(&input).unwrap());
            assert!(
                matches!(outcome, fuzz::Outcome::Refused(_)),
                "{}: {outcome:?}",
                input.display()
            );
            checked += 1;
        }
    }
    assert!(checked >= 2, "{checked} regression inputs");

    // Flipped bits that make a weight NaN (eight 0xff bytes hold one whole aligned float32), in
    // the middle of the arrays: a checkpoint whose checksum was made to match, and a reference
    // checkpoint, which has no checksum.
    for reader in ["checkpoint-arrays", "flax-checkpoint"] {
        let mut input = seed_of(reader);
        let middle = input.len() / 2;
        input[middle..middle + 8].fill(0xff);
        match outcome_of(reader, &input) {
            fuzz::Outcome::Refused(message) => {
                assert!(message.contains("non-finite value"), "{reader}: {message}")
            }
            other => panic!("{reader}: a NaN weight gave {other:?}"),
        }
    }
}

#[test]
fn the_rules_catch_what_they_name() {
    let _alone = alone();
    let target = |read: fn(&std::path::Path) -> anyhow::Result<()>| fuzz::Target {
        name: "rule",
        what: "a reader breaking a rule",
        file: "input",
        seeds: |_| Ok(vec![vec![0]]),
        read,
        names: |_| "input".into(),
        rewrites_case: false,
    };
    let case = tempfile::tempdir().unwrap();
    let outcome = |read| fuzz::try_input(&target(read), case.path(), &[1, 2, 3]).unwrap();
    std::panic::set_hook(Box::new(|_| {}));
    let panicked = outcome(|_| panic!("index out of bounds"));
    let _ = std::panic::take_hook();
    assert_eq!(
        panicked,
        fuzz::Outcome::Panicked("index out of bounds".into())
    );
    let allocated = outcome(|_| {
        std::hint::black_box(vec![1u8; 200 << 20]);
        Ok(())
    });
    // The count is of the whole process: the test harness's threads may free a few bytes meanwhile.
    assert!(
        matches!(allocated, fuzz::Outcome::OverAllocated(n) if n >= (200 << 20) - (1 << 20)),
        "{allocated:?}"
    );
    let unnamed = outcome(|_| anyhow::bail!("corrupt"));
    assert_eq!(unnamed, fuzz::Outcome::Unnamed("corrupt".into()));
    let named = outcome(|case| anyhow::bail!("{}: corrupt", case.join("input").display()));
    assert!(matches!(named, fuzz::Outcome::Refused(_)), "{named:?}");
    assert_eq!(outcome(|_| Ok(())), fuzz::Outcome::Accepted);
}
