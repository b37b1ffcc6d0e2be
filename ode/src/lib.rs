//! ode (placeholder, filled by its issue).
