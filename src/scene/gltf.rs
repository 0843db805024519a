//! glTF 2.0 loader (placeholder until the loader lands).
use super::{LoadOptions, Scene, SceneError};
use std::path::Path;

pub fn load(path: &Path, _opts: &LoadOptions) -> Result<Scene, SceneError> {
    Err(SceneError::Io(format!(
        "{}: glTF loading is not written yet",
        path.display()
    )))
}
