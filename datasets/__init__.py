"""Small numeric data files shipped with emoreact (each with its provenance in README.md)."""
