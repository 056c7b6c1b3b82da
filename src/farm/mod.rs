//! Rendering on a cluster: the batch scripts that split a render into
//! tiles and frames for a scheduler and merge the parts afterwards. Sylva
//! splits and merges; the scheduler schedules.

pub mod slurm;
