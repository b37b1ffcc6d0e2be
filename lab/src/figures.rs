//! `reproduce`: the paper figures.
