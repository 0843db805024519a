//! Embedded scenes.
use super::{Scene, SceneError};
pub fn by_name(name: &str) -> Result<Scene, SceneError> {
    Err(SceneError::Invalid(format!("unknown builtin {name}")))
}
