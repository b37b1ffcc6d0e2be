//! controller_node (placeholder, filled by its issue).
