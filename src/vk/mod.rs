//! vk (in progress)
