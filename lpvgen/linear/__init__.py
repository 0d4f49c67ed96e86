"""Linear-systems numerics with no lpvgen dependency: state-space blocks, diagonal balancing, H∞ norms."""
