//! accum (in progress)
