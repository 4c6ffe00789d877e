//! The reference implementation (docs/reference.md) side by side with idx: its flax checkpoints
//! both ways, and `idx compare-reference`, which runs the reference's own modules next to idx's
//! graphs (docs/compare-reference.md).

pub mod compare;
pub mod flax_checkpoint;
pub mod msgpack;
pub mod names;
