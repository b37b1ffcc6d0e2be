//! msgs (placeholder, filled by its issue).
