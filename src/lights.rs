//! lights (in progress)
