//! Mutation testing of every reader of outside bytes (`targets`): seeded mutations of real files
//! idx writes, each read as idx reads it, with the rules every reader must meet checked on every
//! input. No panic. No input reads for longer than [`SLOW`]. No allocation beyond what the input's
//! size backs ([`allocation_allowance`]). A refusal names the file (or, for an override, the
//! override).
//!
//! The same engine runs bounded and seeded inside `make test` (tests/fuzz.rs) and for as long as
//! asked by `make fuzz READER=… SECONDS=…`. It is a mutation engine, not a coverage-guided one:
//! its mutations are chosen to reach the checks that matter (length fields set to huge values,
//! truncations, flipped bits, spliced tokens), and docs/reliability.md gives its figures.

pub mod allocator;
mod mutate;
pub mod targets;

use crate::seeded::SplitMix64;
use anyhow::{Context, Result};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub use mutate::mutate;

/// One reader of outside bytes, and the case it reads them in.
pub struct Target {
    pub name: &'static str,
    /// What is read, for the report.
    pub what: &'static str,
    /// The file, inside the case directory, that each input is written to.
    pub file: &'static str,
    /// Builds the case directory (the files besides `file` that the reader needs) and returns the
    /// seed inputs: files as idx writes them.
    pub seeds: fn(&Path) -> Result<Vec<Vec<u8>>>,
    /// Reads the case directory as idx does; `Err` is a refusal.
    pub read: fn(&Path) -> Result<()>,
    /// The text every refusal must contain (the file's name unless the target says otherwise).
    pub names: fn(&Path) -> String,
    /// Whether `read` rewrites other files of the case (a checksum made to match), so that the
    /// case is restored before each input: every input is then read from the same case.
    pub rewrites_case: bool,
}

/// An input taking longer than this counts as a hang.
pub const SLOW: Duration = Duration::from_secs(5);

/// The most bytes one read may allocate beyond what it started with: a fixed room for the
/// reader's own structures, and a multiple of the input (decoding, checksums, copies).
pub fn allocation_allowance(input_len: usize) -> usize {
    (64 << 20) + 16 * input_len
}

/// What became of one input.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Accepted,
    /// A refusal naming the input, with its message.
    Refused(String),
    /// A refusal whose message does not name the input.
    Unnamed(String),
    Panicked(String),
    Slow(Duration),
    OverAllocated(usize),
}

impl Outcome {
    /// Whether the outcome breaks a rule.
    pub fn is_failure(&self) -> bool {
        !matches!(self, Outcome::Accepted | Outcome::Refused(_))
    }
}

/// Counts per outcome for one target.
#[derive(Clone, Debug, Default)]
pub struct Tally {
    pub inputs: usize,
    pub accepted: usize,
    pub refused: usize,
    pub unnamed: usize,
    pub panicked: usize,
    pub slow: usize,
    pub over_allocated: usize,
    /// The inputs that broke a rule, written to the failure directory, with their outcomes.
    pub failures: Vec<(PathBuf, Outcome)>,
}

impl Tally {
    fn add(&mut self, outcome: &Outcome) {
        self.inputs += 1;
        match outcome {
            Outcome::Accepted => self.accepted += 1,
            Outcome::Refused(_) => self.refused += 1,
            Outcome::Unnamed(_) => self.unnamed += 1,
            Outcome::Panicked(_) => self.panicked += 1,
            Outcome::Slow(_) => self.slow += 1,
            Outcome::OverAllocated(_) => self.over_allocated += 1,
        }
    }
}

/// Reads `input` as `target` does, in the prepared case directory `case`.
pub fn try_input(target: &Target, case: &Path, input: &[u8]) -> Result<Outcome> {
    let path = case.join(target.file);
    std::fs::write(&path, input).with_context(|| format!("writing {}", path.display()))?;
    let before = allocator::reset_peak();
    let start = Instant::now();
    let result = catch_unwind(AssertUnwindSafe(|| (target.read)(case)));
    let took = start.elapsed();
    let allocated = allocator::peak().saturating_sub(before);
    Ok(match result {
        Err(panic) => Outcome::Panicked(panic_message(&panic)),
        Ok(_) if allocator::is_counting() && allocated > allocation_allowance(input.len()) => {
            Outcome::OverAllocated(allocated)
        }
        Ok(_) if took > SLOW => Outcome::Slow(took),
        Ok(Ok(())) => Outcome::Accepted,
        Ok(Err(e)) => {
            let message = format!("{e:#}");
            if message.contains(&(target.names)(case)) {
                Outcome::Refused(message)
            } else {
                Outcome::Unnamed(message)
            }
        }
    })
}

fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    (panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

/// How long a campaign runs.
#[derive(Clone, Copy, Debug)]
pub enum Budget {
    Inputs(usize),
    Time(Duration),
}

/// Runs `target` on its seeds and then on mutations of them (1 to 4 stacked, drawn from `seed`)
/// until the budget is spent. Inputs that break a rule are written to `failures`.
pub fn campaign(
    target: &Target,
    work: &Path,
    budget: Budget,
    seed: u64,
    failures: &Path,
) -> Result<Tally> {
    let case = work.join(target.name);
    std::fs::create_dir_all(&case).with_context(|| format!("creating {}", case.display()))?;
    let seeds = (target.seeds)(&case).with_context(|| format!("seeding {}", target.name))?;
    let pristine = match target.rewrites_case {
        true => snapshot(&case)?,
        false => Vec::new(),
    };
    anyhow::ensure!(!seeds.is_empty(), "{}: no seed inputs", target.name);
    let mut rng = SplitMix64::new(seed);
    let mut tally = Tally::default();
    let start = Instant::now();
    let mut n = 0usize;
    loop {
        let done = match budget {
            Budget::Inputs(count) => n >= count,
            Budget::Time(limit) => start.elapsed() >= limit,
        };
        if done {
            break;
        }
        let input = if n < seeds.len() {
            seeds[n].clone()
        } else {
            let base = &seeds[rng.next_u64() as usize % seeds.len()];
            let other = &seeds[rng.next_u64() as usize % seeds.len()];
            mutate(base, other, &mut rng)
        };
        for (path, bytes) in &pristine {
            std::fs::write(path, bytes).with_context(|| format!("restoring {}", path.display()))?;
        }
        let outcome = try_input(target, &case, &input)?;
        if n < seeds.len() && outcome != Outcome::Accepted {
            anyhow::bail!("{}: seed {n} is not accepted: {outcome:?}", target.name);
        }
        tally.add(&outcome);
        if outcome.is_failure() {
            std::fs::create_dir_all(failures)?;
            let saved = failures.join(format!("{}-{seed}-{n}", target.name));
            std::fs::write(&saved, &input)?;
            tally.failures.push((saved, outcome));
        }
        n += 1;
    }
    Ok(tally)
}

/// Every file under `dir`, with its bytes.
pub fn snapshot(dir: &Path) -> Result<Vec<(PathBuf, Vec<u8>)>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let path = entry?.path();
        if path.is_dir() {
            files.extend(snapshot(&path)?);
        } else {
            let bytes = std::fs::read(&path)?;
            files.push((path, bytes));
        }
    }
    Ok(files)
}

/// The report's table: one row per target.
pub fn table(rows: &[(&Target, Tally)]) -> String {
    let mut out = String::from(
        "| reader | what | inputs | accepted | clear errors | unnamed errors | panics | hangs | over-allocations |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for (target, t) in rows {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            target.name,
            target.what,
            t.inputs,
            t.accepted,
            t.refused,
            t.unnamed,
            t.panicked,
            t.slow,
            t.over_allocated
        ));
    }
    out
}
