//! ode-sys (placeholder, filled by its issue).
