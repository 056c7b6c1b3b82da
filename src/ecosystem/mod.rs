//! Ecosystem simulation after Deussen et al. 1998.
