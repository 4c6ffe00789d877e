//! `shelf-place`: put the block on the shelf (metaworld 3.1.1's `SawyerShelfPlaceEnvV3` and its
//! scripted policy).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout_apart, f32_xyz, object, within, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "shelf-place",
    model: "sawyer_xyz/sawyer_shelf_placing.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    // metaworld declares it as float32.
    hand_init: f32_xyz(0.0, 0.6, 0.2),
    // Block xyz then goal xyz (the shelf stands 30 cm below the goal).
    layout_low: &[-0.1, 0.5, 0.019, -0.1, 0.8, 0.299],
    layout_high: &[0.1, 0.6, 0.021, 0.1, 0.9, 0.301],
    goal_low: [-0.1, 0.8, 0.299],
    goal_high: [0.1, 0.9, 0.301],
    accept: shelf_away_from_block,
};

/// `reset_model` redraws until the goal is at least 10 cm (in xy) from the block.
fn shelf_away_from_block(layout: &[f64]) -> bool {
    any_layout_apart(layout, 0.1)
}

pub struct ShelfPlace {
    block: usize,
    geom: usize,
    shelf: usize,
    goal_site: usize,
}

impl ShelfPlace {
    pub fn new(sawyer: &Sawyer) -> Result<ShelfPlace> {
        Ok(ShelfPlace {
            block: sawyer.body("obj")?,
            geom: sawyer.geom("objGeom")?,
            shelf: sawyer.body("shelf")?,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for ShelfPlace {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        // The block keeps the height the hand reset left it at.
        let z = sawyer.body_pos(self.block)[2];
        let shelf = [layout[3], layout[4], layout[5] - 0.3];
        sawyer.set_body_pos(self.shelf, &shelf);
        sawyer.forward();
        // The goal site's model position, relative to the shelf, plus the shelf's.
        let site = sawyer.model_site_pos(self.goal_site);
        let target = add(&site, shelf);
        sawyer.set_object_xyz(&[layout[0], layout[1], z]);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(
            sawyer.body_pos(self.block),
            matrix_to_quat(&sawyer.geom_mat(self.geom)),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.07
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let block = add(&obs[4..7], [-0.005, 0.0, 0.015]);
        let shelf_x = obs[36];
        let to = if distance(&hand[..2], &block[..2]) > 0.04 {
            add(&block, [0.0, 0.0, 0.3])
        } else if (hand[2] - block[2]).abs() > 0.04 {
            block
        } else if (hand[0] - shelf_x).abs() > 0.02 {
            [shelf_x, hand[1], 0.3]
        } else if hand[2] < 0.30 {
            add(hand, [0.0, 0.0, 0.30])
        } else {
            add(hand, [0.0, 0.05, 0.0])
        };
        let raw = &obs[4..7];
        let grab = if !within(hand, raw, 0.04, 0.15) {
            -1.0
        } else {
            0.7
        };
        act(hand, to, 25.0, grab)
    }
}
