//! MaskablePPO on burn (placeholder while the module is written).
pub mod agent;
