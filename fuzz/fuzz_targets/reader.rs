//! One coverage-guided target for every reader of outside bytes: `IDX_FUZZ_READER` names the
//! reader (src/fuzz/targets.rs), and `IDX_FUZZ_CORPUS`, if set, receives its seed inputs before
//! libFuzzer reads that directory. An input that breaks a rule (src/fuzz) aborts as a crash.

#![no_main]

use idx::fuzz::{self, Target};
use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

#[global_allocator]
static ALLOCATOR: fuzz::allocator::Counting = fuzz::allocator::Counting;

struct Case {
    target: Target,
    dir: PathBuf,
    pristine: Vec<(PathBuf, Vec<u8>)>,
}

fn case() -> &'static Case {
    static CASE: OnceLock<Case> = OnceLock::new();
    CASE.get_or_init(|| {
        let name = std::env::var("IDX_FUZZ_READER").expect("IDX_FUZZ_READER names the reader");
        let target = (fuzz::targets::all().into_iter())
            .find(|t| t.name == name)
            .unwrap_or_else(|| panic!("IDX_FUZZ_READER={name}: no such reader"));
        let dir = std::env::temp_dir().join(format!("idx-fuzz-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("a case directory");
        let seeds = (target.seeds)(&dir).expect("seeding the case");
        if let Ok(corpus) = std::env::var("IDX_FUZZ_CORPUS") {
            std::fs::create_dir_all(&corpus).expect("the corpus directory");
            for (i, seed) in seeds.iter().enumerate() {
                std::fs::write(PathBuf::from(&corpus).join(format!("seed-{i}")), seed)
                    .expect("writing a seed");
            }
        }
        let pristine = match target.rewrites_case {
            true => fuzz::snapshot(&dir).expect("a snapshot of the case"),
            false => Vec::new(),
        };
        Case {
            target,
            dir,
            pristine,
        }
    })
}

fuzz_target!(init: { case(); }, |data: &[u8]| {
    let case = case();
    for (path, bytes) in &case.pristine {
        std::fs::write(path, bytes).expect("restoring the case");
    }
    let outcome = fuzz::try_input(&case.target, &case.dir, data).expect("writing the input");
    if outcome.is_failure() {
        panic!("{}: {outcome:?}", case.target.name);
    }
});
