//! bvh (in progress)
