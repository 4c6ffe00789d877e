//! The kitchen's seven subtasks (D4RL's `OBS_ELEMENT_INDICES` and `OBS_ELEMENT_GOALS`), the
//! ordered four-subtask contexts, and which of them an episode has completed.

use anyhow::{bail, Result};

/// D4RL's `BONUS_THRESH`: a subtask is done when its elements are this close (L2) to their goal.
pub const SUCCESS_THRESHOLD: f64 = 0.3;
/// Subtasks per context.
pub const PER_CONTEXT: usize = 4;

pub struct Subtask {
    pub name: &'static str,
    /// The relay data's short name (m, k, b, t, s, sl, h).
    pub short: &'static str,
    /// Indices into the 30-d state (9 robot plus 21 object qpos).
    pub elements: &'static [usize],
    pub goal: &'static [f64],
}

/// In the reference's `ALL_TASKS` order, which the goal one-hots and the context indices use.
pub const SUBTASKS: [Subtask; 7] = [
    Subtask {
        name: "bottom burner",
        short: "b",
        elements: &[11, 12],
        goal: &[-0.88, -0.01],
    },
    Subtask {
        name: "top burner",
        short: "t",
        elements: &[15, 16],
        goal: &[-0.92, -0.01],
    },
    Subtask {
        name: "light switch",
        short: "s",
        elements: &[17, 18],
        goal: &[-0.69, -0.05],
    },
    Subtask {
        name: "slide cabinet",
        short: "sl",
        elements: &[19],
        goal: &[0.37],
    },
    Subtask {
        name: "hinge cabinet",
        short: "h",
        elements: &[20, 21],
        goal: &[0.0, 1.45],
    },
    Subtask {
        name: "microwave",
        short: "m",
        elements: &[22],
        goal: &[-0.75],
    },
    Subtask {
        name: "kettle",
        short: "k",
        elements: &[23, 24, 25, 26, 27, 28, 29],
        goal: &[-0.23, 0.75, 1.62, 0.99, 0.0, 0.0, -0.06],
    },
];

/// The 24 task sets of the relay data, in the order; the three evaluation orderings
/// replace the entries with the same sets.
pub const RELAY_CONTEXTS: [&str; 24] = [
    "k-b-h-sl", "k-b-s-sl", "k-s-h-sl", "k-t-b-sl", "k-t-s-sl", "k-b-s-h", "k-t-b-h", "k-t-b-s",
    "m-b-h-sl", "m-b-s-sl", "m-k-b-h", "m-k-b-sl", "m-k-h-sl", "m-k-s-sl", "m-k-t-h", "m-k-t-s",
    "m-t-b-h", "m-t-b-sl", "m-k-s-h", "m-s-h-sl", "m-t-b-s", "m-t-s-h", "t-b-h-sl", "t-b-s-sl",
];

/// The reference's three finetuning and evaluation orderings (`kitchen_split_{0,1,2}`).
pub const EVAL_ORDERINGS: [&str; 3] = ["m-k-s-sl", "b-t-sl-h", "k-b-t-s"];

/// An ordering as the env's context: its subtask indices as f64.
pub fn as_context(order: &[usize; PER_CONTEXT]) -> Vec<f64> {
    order.iter().map(|&t| t as f64).collect()
}

/// The evaluation orderings as contexts.
pub fn eval_contexts() -> Vec<Vec<f64>> {
    EVAL_ORDERINGS
        .iter()
        .map(|o| as_context(&parse_ordering(o).expect("valid")))
        .collect()
}

/// Parses "m-k-s-sl" into subtask indices.
pub fn parse_ordering(text: &str) -> Result<[usize; PER_CONTEXT]> {
    let parts: Vec<&str> = text.split('-').collect();
    let mut order = [0; PER_CONTEXT];
    if parts.len() != PER_CONTEXT {
        bail!("a kitchen ordering names {PER_CONTEXT} subtasks, as m-k-s-sl; got {text:?}");
    }
    for (slot, part) in order.iter_mut().zip(&parts) {
        *slot = SUBTASKS
            .iter()
            .position(|s| s.short == *part)
            .ok_or_else(|| anyhow::anyhow!("{text:?}: unknown kitchen subtask {part:?}"))?;
    }
    Ok(order)
}

/// The 24 contexts of `configs/kitchen.yaml`: the relay task sets, with the sets of the three
/// evaluation orderings given in those orderings.
pub fn scripted_contexts() -> Vec<[usize; PER_CONTEXT]> {
    let evals: Vec<_> = EVAL_ORDERINGS
        .iter()
        .map(|o| parse_ordering(o).expect("valid"))
        .collect();
    RELAY_CONTEXTS
        .iter()
        .map(|text| {
            let order = parse_ordering(text).expect("valid");
            let set = sorted(order);
            *evals.iter().find(|e| sorted(**e) == set).unwrap_or(&order)
        })
        .collect()
}

fn sorted(mut order: [usize; PER_CONTEXT]) -> [usize; PER_CONTEXT] {
    order.sort_unstable();
    order
}

/// A context as the env receives it: four distinct subtask indices, in order.
pub fn context_order(context: &[f64]) -> Result<[usize; PER_CONTEXT]> {
    let mut order = [0; PER_CONTEXT];
    let valid = context.len() == PER_CONTEXT
        && context.iter().zip(order.iter_mut()).all(|(&c, slot)| {
            *slot = c as usize;
            c.fract() == 0.0 && (0.0..SUBTASKS.len() as f64).contains(&c)
        });
    if !valid || sorted(order).windows(2).any(|w| w[0] == w[1]) {
        bail!(
            "a kitchen context is {PER_CONTEXT} distinct subtask indices in 0..{}, got {context:?}",
            SUBTASKS.len()
        );
    }
    Ok(order)
}

/// The reference's 28-d `goal`: four concatenated one-hots over `SUBTASKS`, in context order.
pub fn goal_one_hot(order: &[usize; PER_CONTEXT]) -> Vec<f32> {
    let mut goal = vec![0.0; PER_CONTEXT * SUBTASKS.len()];
    for (k, &task) in order.iter().enumerate() {
        goal[k * SUBTASKS.len() + task] = 1.0;
    }
    goal
}

/// Whether subtask `task` is within the threshold of its goal in `state` (30-d).
pub fn reached(task: usize, state: &[f64]) -> bool {
    let subtask = &SUBTASKS[task];
    let squared: f64 = subtask
        .elements
        .iter()
        .zip(subtask.goal)
        .map(|(&i, g)| (state[i] - g).powi(2))
        .sum();
    squared.sqrt() < SUCCESS_THRESHOLD
}

/// The subtasks an episode has completed. D4RL removes a subtask once it is reached and never
/// restores it, in any order; `ordered` only counts the next one of the context.
#[derive(Clone, Debug)]
pub struct Progress {
    order: [usize; PER_CONTEXT],
    done: [bool; PER_CONTEXT],
    ordered: bool,
}

impl Progress {
    pub fn new(order: [usize; PER_CONTEXT], ordered: bool) -> Progress {
        Progress {
            order,
            done: [false; PER_CONTEXT],
            ordered,
        }
    }

    pub fn update(&mut self, state: &[f64]) {
        for k in 0..PER_CONTEXT {
            if self.ordered && k > 0 && !self.done[k - 1] {
                break;
            }
            if !self.done[k] && reached(self.order[k], state) {
                self.done[k] = true;
            }
        }
    }

    pub fn all_done(&self) -> bool {
        self.done.iter().all(|&d| d)
    }

    /// Whether subtask `task` (a `SUBTASKS` index) is done; false when it is not in the context.
    pub fn is_done(&self, task: usize) -> bool {
        (0..PER_CONTEXT).any(|k| self.order[k] == task && self.done[k])
    }

    /// The first subtask of the context not yet done.
    pub fn next(&self) -> Option<usize> {
        (0..PER_CONTEXT)
            .find(|&k| !self.done[k])
            .map(|k| self.order[k])
    }

    pub fn order(&self) -> &[usize; PER_CONTEXT] {
        &self.order
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_one_hots_match_the_reference() {
        for (split, hot) in
            EVAL_ORDERINGS
                .iter()
                .zip([[5, 13, 16, 24], [0, 8, 17, 25], [6, 7, 15, 23]])
        {
            let goal = goal_one_hot(&parse_ordering(split).unwrap());
            let ones: Vec<usize> = (0..28).filter(|&i| goal[i] == 1.0).collect();
            assert_eq!(ones, hot, "{split}");
        }
    }

    #[test]
    fn scripted_contexts_are_24_distinct_sets_with_the_evaluation_orderings() {
        let contexts = scripted_contexts();
        let sets: std::collections::BTreeSet<_> = contexts.iter().map(|c| sorted(*c)).collect();
        assert_eq!(sets.len(), 24);
        for eval in EVAL_ORDERINGS {
            assert!(contexts.contains(&parse_ordering(eval).unwrap()), "{eval}");
        }
        assert!(context_order(&[5.0, 6.0, 2.0, 2.0]).is_err());
        assert!(context_order(&[5.0, 6.0, 2.0, 7.0]).is_err());
        assert_eq!(context_order(&[5.0, 6.0, 2.0, 3.0]).unwrap(), [5, 6, 2, 3]);
    }

    /// At the goal, just inside and just outside the 0.3 threshold (D4RL's `distance < 0.3`).
    #[test]
    fn success_is_d4rl_threshold() {
        for (task, subtask) in SUBTASKS.iter().enumerate() {
            for (offset, expect) in [(0.0, true), (0.299, true), (0.301, false)] {
                let mut state = [0.0; 30];
                for (&i, &g) in subtask.elements.iter().zip(subtask.goal) {
                    state[i] = g;
                }
                state[subtask.elements[0]] += offset;
                assert_eq!(reached(task, &state), expect, "{} {offset}", subtask.name);
            }
        }
    }

    #[test]
    fn ordered_progress_waits_for_the_earlier_subtasks() {
        let order = parse_ordering("m-k-s-sl").unwrap();
        let mut state = [0.0; 30];
        state[19] = 0.37; // the slide cabinet, last of the four
        let mut any = Progress::new(order, false);
        let mut ordered = Progress::new(order, true);
        any.update(&state);
        ordered.update(&state);
        assert_eq!(any.next(), Some(5));
        assert!(any.done[3] && !ordered.done[3]);
    }
}
