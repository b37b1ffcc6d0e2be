//! lab (placeholder, filled by its issue).
