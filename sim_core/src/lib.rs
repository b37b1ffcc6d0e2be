//! sim_core (placeholder, filled by its issue).
