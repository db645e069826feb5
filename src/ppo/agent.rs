//! A checkpoint as a planner.
use std::path::Path;
/// Load a checkpoint as a planner factory.
///
/// # Errors
/// Always, for now.
pub fn checkpoint_planner(
    path: &Path,
    _label: Option<String>,
) -> crate::Result<Box<dyn crate::eval::PlannerFactory>> {
    Err(crate::Error::Checkpoint {
        path: path.into(),
        message: "PPO not built yet".into(),
    })
}
